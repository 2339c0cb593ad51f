"""The joint reference an IK solution becomes: a C4 quintic spline through joint samples.

The IK gives joint coordinates on a uniform time grid. A quintic interpolating spline
(not-a-knot, scipy's ``make_interp_spline(k=5)``) through them is C4, so ``q_ref``, ``v_ref`` and
``a_ref`` are exact derivatives of one function (the controllers need ``a_ref``; the continuous
mode evaluates the reference at arbitrary times). Each interval's polynomial is stored as quintic
Hermite coefficients (the spline's value, first and second derivative at both ends determine it
exactly), so one evaluation is a 3 x 6 by 6 x nv product: no search, no scipy call on the hot path.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm.errors import ParameterError, ShapeError
from fnftsm.reference import Reference

__all__ = ["SplineReference", "TaskReference"]

FloatArray = NDArray[np.float64]


def _hermite_coefficients(h: float, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
    """Per-interval quintic coefficients (lowest power first) from knot values, shape (M, 6, nv)."""
    q0, q1, v0, v1, a0, a1 = q[:-1], q[1:], v[:-1], v[1:], a[:-1], a[1:]
    dq = q1 - q0 - v0 * h - 0.5 * a0 * h * h
    dv = v1 - v0 - a0 * h
    da = a1 - a0
    c3 = (10.0 * dq - 4.0 * dv * h + 0.5 * da * h * h) / h**3
    c4 = (-15.0 * dq + 7.0 * dv * h - da * h * h) / h**4
    c5 = (6.0 * dq - 3.0 * dv * h + 0.5 * da * h * h) / h**5
    return np.stack([q0, v0, 0.5 * a0, c3, c4, c5], axis=1)


class SplineReference(Reference):
    """A joint reference interpolating samples on a uniform grid with a C4 quintic spline.

    On ``[t0, t0 + (K-1) h]`` the reference is the spline; outside it holds the end sample
    (zero velocity and acceleration), as :class:`~fnftsm.reference.QuinticReference` does.

    Args:
        t0: time of the first sample [s].
        h: sample spacing [s], > 0.
        coordinates: joint coordinates [rad or m], shape (K, nv), K >= 6 (continuous joints unwrapped).
        description: the JSON description :meth:`to_dict` returns (what the samples were made from).

    Raises:
        ShapeError: ``coordinates`` is not (K, nv) with K >= 6.
        ParameterError: ``h`` is not positive or a sample is not finite.
    """

    def __init__(self, t0: float, h: float, coordinates: ArrayLike, description: dict[str, Any] | None = None):
        from scipy.interpolate import make_interp_spline

        c = np.asarray(coordinates, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] < 6 or c.shape[1] < 1:
            raise ShapeError("coordinates", (-1, -1), c.shape, "pass at least 6 samples of nv coordinates, (K, nv)")
        if not np.all(np.isfinite(c)):
            raise ParameterError("the joint samples hold NaN or inf; a spline reference needs finite samples")
        if not (np.isfinite(h) and h > 0):
            raise ParameterError(f"h = {h!r} s must be a positive sample spacing")
        self.nv = int(c.shape[1])
        self.t0, self.h = float(t0), float(h)
        self.samples = c
        self.t_end = self.t0 + (c.shape[0] - 1) * self.h
        times = self.t0 + self.h * np.arange(c.shape[0])
        spline = make_interp_spline(times, c, k=5, axis=0)
        self._coef = _hermite_coefficients(self.h, c, spline(times, 1), spline(times, 2))
        self._last = self._coef.shape[0] - 1
        self._inv_h = 1.0 / self.h
        self._end = c[-1].copy()
        self._start = c[0].copy()
        self._zero = np.zeros(self.nv)
        self._description = dict(description or {"type": "SplineReference"})

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at one time [s]; see :meth:`Reference.evaluate`."""
        x = (t - self.t0) * self._inv_h
        if x < 0.0:
            return self._start.copy(), self._zero.copy(), self._zero.copy()
        i = int(x)
        if i > self._last:
            if x > self._last + 1.0:
                return self._end.copy(), self._zero.copy(), self._zero.copy()
            i = self._last
        s = t - self.t0 - i * self.h
        s2 = s * s
        s3 = s2 * s
        basis = np.array(
            [
                [1.0, s, s2, s3, s2 * s2, s3 * s2],
                [0.0, 1.0, 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s2 * s2],
                [0.0, 0.0, 2.0, 6.0 * s, 12.0 * s2, 20.0 * s3],
            ]
        )
        out = basis @ self._coef[i]
        return out[0], out[1], out[2]

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at times (N,) [s]; see :meth:`Reference.evaluate_many`."""
        ts = np.asarray(t, dtype=np.float64).reshape(-1)
        x = (ts - self.t0) * self._inv_h
        i = np.clip(np.floor(x).astype(np.int64), 0, self._last)
        s = ts - self.t0 - i * self.h
        ones, zeros = np.ones_like(s), np.zeros_like(s)
        pw = np.stack([ones, s, s**2, s**3, s**4, s**5], axis=1)
        dpw = np.stack([zeros, ones, 2 * s, 3 * s**2, 4 * s**3, 5 * s**4], axis=1)
        ddpw = np.stack([zeros, zeros, 2 * ones, 6 * s, 12 * s**2, 20 * s**3], axis=1)
        c = self._coef[i]
        q = np.einsum("nk,nkv->nv", pw, c)
        v = np.einsum("nk,nkv->nv", dpw, c)
        a = np.einsum("nk,nkv->nv", ddpw, c)
        before, after = x < 0.0, x > self._last + 1.0
        q[before], q[after] = self._start, self._end
        v[before | after] = 0.0
        a[before | after] = 0.0
        return q, v, a

    def to_dict(self) -> dict[str, Any]:
        """The description given at construction (what the samples were computed from)."""
        return dict(self._description)


class TaskReference(SplineReference):
    """The joint reference of a tool path: IK samples on the nominal model, splined.

    Built by :func:`fnftsm.task.ik.solve_path`; besides the joint reference it carries the
    anchored (absolute) path, the tool frame and the IK's residual at every sample.

    Attributes:
        frame: the tool frame's name.
        path: the absolute target path (:meth:`~fnftsm.task.paths.Path.anchored`).
        residual_position: distance between the IK solution's tool and the target per sample [m], (K,).
        residual_orientation: orientation angle between them per sample [rad], (K,) (zeros when untracked).
        orientation_tracked: whether the IK tracked the orientation (else position only).
        home: the IK's start configuration in joint coordinates [rad or m], (nv,).
        seconds: wall time the IK took [s] (0 for a cached copy's later uses).
    """

    def __init__(
        self,
        t0: float,
        h: float,
        coordinates: ArrayLike,
        *,
        frame: str,
        path: Any,
        residual_position: ArrayLike,
        residual_orientation: ArrayLike,
        orientation_tracked: bool,
        home: ArrayLike,
        robot: str,
        seconds: float,
    ) -> None:
        self.frame = str(frame)
        self.path = path
        self.residual_position = np.asarray(residual_position, dtype=np.float64)
        self.residual_orientation = np.asarray(residual_orientation, dtype=np.float64)
        self.orientation_tracked = bool(orientation_tracked)
        self.home = np.asarray(home, dtype=np.float64)
        self.robot = str(robot)
        self.seconds = float(seconds)
        super().__init__(t0, h, coordinates, None)

    def residual(self) -> dict[str, float]:
        """The IK residual: max and RMS position [mm], max orientation [deg] over the samples."""
        return {
            "max_position_mm": float(np.max(self.residual_position) * 1e3),
            "rms_position_mm": float(np.sqrt(np.mean(self.residual_position**2)) * 1e3),
            "max_orientation_deg": float(np.degrees(np.max(self.residual_orientation))),
        }

    def to_dict(self) -> dict[str, Any]:
        """What the reference was computed from, and the IK's residual (JSON-friendly)."""
        return {
            "type": "TaskReference",
            "robot": self.robot,
            "frame": self.frame,
            "path": self.path.to_dict(),
            "orientation_tracked": self.orientation_tracked,
            "t0": self.t0,
            "h": self.h,
            "t_end": self.t_end,
            "home": self.home.tolist(),
            "ik_residual": self.residual(),
            "ik_seconds": self.seconds,
        }

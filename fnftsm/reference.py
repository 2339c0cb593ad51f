"""Joint-space reference trajectories with analytic derivatives.

A reference gives the desired joint coordinates ``q_ref(t)``, velocities ``v_ref(t)`` and
accelerations ``a_ref(t)``; each is a vector of length ``nv``. References live in *joint
coordinates*: one number per velocity degree of freedom (an angle [rad] for a revolute or
continuous joint, a displacement [m] for a prismatic joint). For continuous (unbounded)
joints, whose Pinocchio configuration is (cos θ, sin θ), the simulator maps these coordinates
to Pinocchio configurations; references never see Pinocchio.

:meth:`Reference.evaluate` is on the hot path (called at every control step): it does no
validation and works on arrays precomputed at construction. :meth:`Reference.evaluate_many`
is the vectorized form for logging and plotting; its outputs are time-major, shape (N, nv).
Constructors validate their inputs (shapes, finiteness, increasing times).
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._validation import joint_vector, per_joint, sample_times
from fnftsm.errors import NonFiniteError, ParameterError, ShapeError

__all__ = [
    "LIMIT_MARGIN",
    "ConstantReference",
    "PaperReference",
    "QuinticReference",
    "Reference",
    "SinusoidReference",
    "amplitude_within",
]

FloatArray = NDArray[np.float64]


#: Share of the distance to a position limit a default sinusoid keeps free (it swings over 90 % of it at most).
LIMIT_MARGIN = 0.1


def amplitude_within(
    home: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    amplitude: float,
    *,
    velocity_limit: ArrayLike | None = None,
    frequency: float | None = None,
) -> FloatArray:
    """Per-joint sinusoid amplitudes [rad or m] no larger than ``amplitude`` that keep ``home ± A`` inside the limits.

    Each joint swings at most over ``1 - LIMIT_MARGIN`` of its distance to the nearer limit; a joint with no
    limits (``±inf``) keeps ``amplitude``; a home posture on a limit gives that joint amplitude 0. With
    ``velocity_limit`` [rad/s or m/s] and ``frequency`` [Hz], the peak velocity ``2 pi f A`` also stays
    within ``1 - LIMIT_MARGIN`` of each joint's limit (limits 0 or inf: none).
    """
    h = np.asarray(home, dtype=float)
    room = np.minimum(h - np.asarray(lower, dtype=float), np.asarray(upper, dtype=float) - h)
    out: FloatArray = np.minimum(abs(float(amplitude)), np.maximum(room, 0.0) * (1.0 - LIMIT_MARGIN))
    if velocity_limit is not None and frequency is not None and frequency > 0:
        vlim = np.asarray(velocity_limit, dtype=float)
        fast = np.where((vlim > 0) & np.isfinite(vlim), vlim * (1.0 - LIMIT_MARGIN) / (2 * np.pi * frequency), np.inf)
        out = np.minimum(out, fast)
    return out


class Reference(ABC):
    """Joint-space reference trajectory ``t -> (q_ref, v_ref, a_ref)``.

    Subclasses implement :meth:`evaluate` and may override :meth:`evaluate_many` with a
    vectorized version (the default loops over :meth:`evaluate`).

    Attributes:
        nv: number of joint coordinates (one per velocity degree of freedom).
    """

    nv: int

    @abstractmethod
    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate the reference at one time; hot path, no validation.

        Args:
            t: time [s].

        Returns:
            ``(q_ref, v_ref, a_ref)``, fresh float64 arrays of shape (nv,) each, in
            [rad], [rad/s], [rad/s²] for revolute joints ([m], [m/s], [m/s²] for prismatic).
        """

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate the reference at many times.

        Args:
            t: sample times [s], shape (N,).

        Returns:
            ``(Q, V, A)``, time-major float64 arrays of shape (N, nv) each.
        """
        ts = sample_times(t)
        q = np.empty((ts.size, self.nv))
        v = np.empty((ts.size, self.nv))
        a = np.empty((ts.size, self.nv))
        for k, tk in enumerate(ts):
            q[k], v[k], a[k] = self.evaluate(float(tk))
        return q, v, a

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serializable description (class name and parameters) for metadata."""

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "type")
        return f"{type(self).__name__}({params})"


class PaperReference(Reference):
    """The paper's two-joint reference: ``q1 = cos(π t)``, ``q2 = sin(π t)`` [rad].

    Derivatives: ``v = π (-sin π t, cos π t)``, ``a = -π² (cos π t, sin π t)``.
    """

    def __init__(self) -> None:
        self.nv = 2

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at one time [s]; see :meth:`Reference.evaluate`."""
        c = math.cos(math.pi * t)
        s = math.sin(math.pi * t)
        w = math.pi
        w2 = w * w
        return np.array([c, s]), np.array([-w * s, w * c]), np.array([-w2 * c, -w2 * s])

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at times (N,) [s]; see :meth:`Reference.evaluate_many`."""
        ts = sample_times(t)
        c = np.cos(np.pi * ts)
        s = np.sin(np.pi * ts)
        w = np.pi
        q = np.column_stack([c, s])
        v = np.column_stack([-w * s, w * c])
        a = np.column_stack([-w * w * c, -w * w * s])
        return q, v, a

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serializable description for metadata."""
        return {"type": "PaperReference"}


class SinusoidReference(Reference):
    """Per-joint sinusoids about a home configuration.

    ``q_j(t) = home_j + A_j sin(2π f_j t + φ_j)``, so ``v_j = A_j ω_j cos(ω_j t + φ_j)`` and
    ``a_j = -A_j ω_j² sin(ω_j t + φ_j)`` with ``ω_j = 2π f_j``.

    Args:
        home: centre configuration [rad or m], shape (nv,); fixes ``nv``.
        amplitude: amplitude ``A`` [rad or m], scalar or shape (nv,); may be zero or negative.
        frequency: frequency ``f`` [Hz], scalar or shape (nv,); must be >= 0.
        phase: phase ``φ`` [rad], scalar or shape (nv,).

    Raises:
        ShapeError: an argument has the wrong shape.
        NonFiniteError: an argument holds NaN or inf.
        ParameterError: a frequency is negative.
    """

    def __init__(self, home: ArrayLike, amplitude: ArrayLike, frequency: ArrayLike, phase: ArrayLike = 0.0):
        self.home = joint_vector("home", home)
        self.nv = int(self.home.size)
        self.amplitude = per_joint("amplitude", amplitude, self.nv)
        self.frequency = per_joint("frequency", frequency, self.nv, nonnegative=True, rule="a frequency in Hz")
        self.phase = per_joint("phase", phase, self.nv)
        self._omega = 2.0 * np.pi * self.frequency
        self._aw = self.amplitude * self._omega
        self._aw2 = self._aw * self._omega

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at one time [s]; see :meth:`Reference.evaluate`."""
        arg = self._omega * t + self.phase
        s = np.sin(arg)
        return self.home + self.amplitude * s, self._aw * np.cos(arg), -self._aw2 * s

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at times (N,) [s]; see :meth:`Reference.evaluate_many`."""
        ts = sample_times(t)
        arg = ts[:, None] * self._omega + self.phase
        s = np.sin(arg)
        return self.home + self.amplitude * s, self._aw * np.cos(arg), -self._aw2 * s

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serializable description for metadata."""
        return {
            "type": "SinusoidReference",
            "home": self.home.tolist(),
            "amplitude": self.amplitude.tolist(),
            "frequency": self.frequency.tolist(),
            "phase": self.phase.tolist(),
        }


class QuinticReference(Reference):
    """Piecewise quintic (minimum-jerk) rest-to-rest motion through waypoints.

    On segment ``k``, ``t_k <= t <= t_{k+1}``, with ``T = t_{k+1} - t_k``, ``σ = (t - t_k)/T``
    and ``Δ = p_{k+1} - p_k``::

        q = p_k + Δ (10σ³ - 15σ⁴ + 6σ⁵)
        v = Δ/T  (30σ² - 60σ³ + 30σ⁴)
        a = Δ/T² (60σ - 180σ² + 120σ³)

    The velocity and the acceleration are zero at every waypoint, so the robot comes to rest
    at each waypoint and the trajectory is C2 (the jerk jumps at waypoints). Before ``times[0]``
    the reference holds ``waypoints[0]``, after ``times[-1]`` it holds ``waypoints[-1]``
    (zero velocity and acceleration).

    Args:
        waypoints: configurations [rad or m], shape (K, nv) with K >= 1.
        times: waypoint times [s], shape (K,), strictly increasing.

    Raises:
        ShapeError: ``waypoints`` is not 2-D or ``times`` does not have K entries.
        NonFiniteError: an input holds NaN or inf.
        ParameterError: ``times`` is not strictly increasing.
    """

    def __init__(self, waypoints: ArrayLike, times: ArrayLike):
        wp = np.asarray(waypoints, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[0] < 1 or wp.shape[1] < 1:
            raise ShapeError("waypoints", (-1, -1), wp.shape, "pass one row per waypoint, shape (K, nv)")
        tm = np.asarray(times, dtype=np.float64)
        if tm.shape != (wp.shape[0],):
            raise ShapeError("times", (wp.shape[0],), tm.shape, "pass one time per waypoint row")
        if not np.all(np.isfinite(wp)):
            raise NonFiniteError("waypoints", wp)
        if not np.all(np.isfinite(tm)):
            raise NonFiniteError("times", tm)
        if tm.size > 1 and np.any(np.diff(tm) <= 0):
            k = int(np.flatnonzero(np.diff(tm) <= 0)[0])
            raise ParameterError(
                f"times must be strictly increasing, but times[{k}] = {tm[k]!r} s >= "
                f"times[{k + 1}] = {tm[k + 1]!r} s; sort the waypoints by time and drop duplicates"
            )
        self.nv = int(wp.shape[1])
        self.waypoints = wp.copy()
        self.times = tm.copy()
        # Precomputed per segment for the hot path.
        self._t_list: list[float] = tm.tolist()
        self._t0 = tm[:-1].copy()
        self._inv_T = 1.0 / np.diff(tm)
        self._delta = np.diff(wp, axis=0)
        self._dv = self._delta * self._inv_T[:, None]
        self._da = self._dv * self._inv_T[:, None]
        self._zero = np.zeros(self.nv)

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at one time [s]; see :meth:`Reference.evaluate`."""
        tl = self._t_list
        if t <= tl[0]:
            return self.waypoints[0].copy(), self._zero.copy(), self._zero.copy()
        if t >= tl[-1]:
            return self.waypoints[-1].copy(), self._zero.copy(), self._zero.copy()
        k = bisect.bisect_right(tl, t) - 1
        s = (t - tl[k]) * self._inv_T[k]
        s2 = s * s
        s3 = s2 * s
        pos = s3 * (10.0 - 15.0 * s + 6.0 * s2)
        vel = 30.0 * s2 * (1.0 - 2.0 * s + s2)
        acc = 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2)
        return self.waypoints[k] + pos * self._delta[k], vel * self._dv[k], acc * self._da[k]

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at times (N,) [s]; see :meth:`Reference.evaluate_many`."""
        ts = sample_times(t)
        n = ts.size
        if self.times.size == 1:
            q = np.broadcast_to(self.waypoints[0], (n, self.nv)).copy()
            return q, np.zeros((n, self.nv)), np.zeros((n, self.nv))
        # Clamping σ to [0, 1] gives the hold phases for free: σ = 0 on the first segment
        # before times[0] and σ = 1 on the last segment after times[-1].
        k = np.clip(np.searchsorted(self.times, ts, side="right") - 1, 0, self.times.size - 2)
        s = np.clip((ts - self._t0[k]) * self._inv_T[k], 0.0, 1.0)[:, None]
        s2 = s * s
        pos = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        vel = 30.0 * s2 * (1.0 - 2.0 * s + s2)
        acc = 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2)
        return self.waypoints[k] + pos * self._delta[k], vel * self._dv[k], acc * self._da[k]

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serializable description for metadata."""
        return {
            "type": "QuinticReference",
            "waypoints": self.waypoints.tolist(),
            "times": self.times.tolist(),
        }


class ConstantReference(Reference):
    """A constant set point: ``q_ref = q``, ``v_ref = a_ref = 0``.

    Args:
        q: set point [rad or m], shape (nv,).

    Raises:
        ShapeError: ``q`` is not a non-empty vector.
        NonFiniteError: ``q`` holds NaN or inf.
    """

    def __init__(self, q: ArrayLike):
        self.q = joint_vector("q", q)
        self.nv = int(self.q.size)
        self._zero = np.zeros(self.nv)

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at one time [s]; see :meth:`Reference.evaluate`."""
        return self.q.copy(), self._zero.copy(), self._zero.copy()

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate at times (N,) [s]; see :meth:`Reference.evaluate_many`."""
        n = sample_times(t).size
        q = np.broadcast_to(self.q, (n, self.nv)).copy()
        return q, np.zeros((n, self.nv)), np.zeros((n, self.nv))

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serializable description for metadata."""
        return {"type": "ConstantReference", "q": self.q.tolist()}

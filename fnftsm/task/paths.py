"""Time-parametrised tool pose paths in Cartesian space.

A path gives the tool frame's desired world position ``p(t)`` [m] and orientation ``R(t)`` (a
rotation matrix) for ``t >= 0`` [s]. Positions are time-major, shape (N, 3); rotations (N, 3, 3).
The orientation is held constant unless the path gives one.

A path may be *relative*: a circle or Lissajous figure without a centre, a line given as an
offset, a path without an orientation. :meth:`Path.anchored` turns it into an absolute path from
the tool's home pose (the pose of the IK's start configuration): an unanchored path starts at the
tool's home position at ``t = 0`` and keeps the home orientation. The anchored path's
:meth:`Path.to_dict` describes the target completely (world centre, plane normal, start angle,
orientation), so metrics, replays and reports rebuild the target from a result's metadata.

Planes are ``"xy"``, ``"xz"``, ``"yz"``, a normal vector (3,), or ``"auto"``: the plane in which the
tool moves most easily at its home pose (the two largest singular directions of the position
Jacobian). On a planar arm such as the paper's two-link arm (joint axes along y) ``"auto"`` is the
arm's own x-z plane, so a default circle lies where the arm can follow it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._validation import as_vector, finite_scalar, positive_scalar, sample_times
from fnftsm.errors import NonFiniteError, ParameterError, ShapeError

__all__ = [
    "PLANES",
    "CirclePath",
    "LinePath",
    "LissajousPath",
    "Path",
    "SampledPath",
    "ToolPose",
    "plane_basis",
    "rotation_from_quaternion",
    "rotation_to_quaternion",
]

FloatArray = NDArray[np.float64]

#: Named planes -> (u, w): the in-plane axes; the normal is u x w.
PLANES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "xy": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "yz": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "xz": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
}


@dataclass(frozen=True)
class ToolPose:
    """A tool pose: world position [m] (3,) and rotation matrix (3, 3); ``plane`` the auto plane (u, w)."""

    position: FloatArray
    rotation: FloatArray
    plane: tuple[FloatArray, FloatArray] | None = None


def _vector3(name: str, value: Any) -> FloatArray:
    return as_vector(name, value, 3, hint="pass three numbers x, y, z")


def _increasing_times(name: str, value: ArrayLike, row: str, fix: str) -> FloatArray:
    """Times [s] (K,): finite, from >= 0 and strictly increasing; else an error naming the first bad ``row``."""
    tm = sample_times(value)
    if not np.all(np.isfinite(tm)):
        raise ParameterError(f"{name} hold NaN or inf; every time [s] must be finite")
    bad = np.flatnonzero(np.diff(tm) <= 0)
    if tm.size and (tm[0] < 0 or bad.size):
        k = int(bad[0]) if bad.size else 0
        after = f", next {float(tm[k + 1]):g} s" if k + 1 < tm.size else ""
        raise ParameterError(
            f"{name} must start at >= 0 and increase strictly ({row} {k + 1}: t = {float(tm[k]):g} s{after}); {fix}"
        )
    return tm


def rotation_from_quaternion(quat: ArrayLike) -> FloatArray:
    """Rotation matrices from unit quaternions ``(x, y, z, w)`` (scipy's order), shape (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(quat, dtype=np.float64)
    return np.asarray(Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape((*q.shape[:-1], 3, 3)))


def rotation_to_quaternion(rot: ArrayLike) -> FloatArray:
    """Unit quaternions ``(x, y, z, w)`` of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rot, dtype=np.float64)
    return np.asarray(Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat().reshape((*r.shape[:-2], 4)))


def _quaternion(name: str, value: Any) -> FloatArray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} = {value!r} must be a finite quaternion (x, y, z, w)")
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > 1e-6:
        raise ParameterError(
            f"{name} = {arr.tolist()} has norm {norm:.6g}; a rotation quaternion (x, y, z, w) has norm 1"
        )
    return arr / norm


def plane_basis(plane: str | ArrayLike, home: ToolPose | None = None) -> tuple[FloatArray, FloatArray]:
    """The in-plane unit axes (u, w) of a plane name, a normal vector, or ``"auto"`` (needs ``home.plane``).

    Raises:
        ParameterError: an unknown plane name, a zero normal, or ``"auto"`` without a home pose.
    """
    if isinstance(plane, str):
        key = {"zx": "xz", "zy": "yz", "yx": "xy"}.get(plane, plane)
        if key == "auto":
            if home is None or home.plane is None:
                raise ParameterError("plane = 'auto' needs the robot's home pose; anchor the path first")
            return home.plane
        if key not in PLANES:
            raise ParameterError(
                f"plane = {plane!r} is unknown; valid: auto, {', '.join(PLANES)} or a normal (x, y, z)"
            )
        axes = PLANES[key]
        return np.array(axes[0]), np.array(axes[1])
    n = _vector3("plane normal", plane)
    norm = float(np.linalg.norm(n))
    if norm < 1e-12:
        raise ParameterError(f"plane normal {n.tolist()} is zero; pass a non-zero vector (x, y, z)")
    n = n / norm
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]  # the world axis least aligned with n, for a stable u
    e1 = np.cross(axis, n)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _plane_value(plane: Any) -> str | list[float]:
    if isinstance(plane, str):
        plane_basis(plane, ToolPose(np.zeros(3), np.eye(3), (np.eye(3)[0], np.eye(3)[1])))  # validates the name
        return plane
    return _vector3("plane normal", plane).tolist()


def _smooth_step(s: FloatArray) -> FloatArray:
    """Quintic rest-to-rest time law ``10 s^3 - 15 s^4 + 6 s^5`` on s clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


class Path(ABC):
    """A tool pose path ``t -> (p(t), R(t))``; subclasses are one kind of path each.

    Attributes:
        kind: the name used in descriptions (``to_dict()["type"]``) and in ``--path kind:...``.
    """

    kind: ClassVar[str]

    def __init__(self, orientation: ArrayLike | None = None) -> None:
        self.orientation = _quaternion("orientation", orientation)

    @property
    def absolute(self) -> bool:
        """True when the path needs no home pose (world geometry and an orientation)."""
        return self.orientation is not None

    @abstractmethod
    def positions(self, t: ArrayLike) -> FloatArray:
        """World positions [m] at times ``t`` [s], shape (N, 3); the path must be absolute."""

    def rotations(self, t: ArrayLike) -> FloatArray:
        """World rotation matrices at times ``t`` [s], shape (N, 3, 3) (held constant unless given)."""
        ts = sample_times(t)
        if self.orientation is None:
            raise ParameterError(f"{self.kind} path has no orientation yet; anchor it to the tool's home pose first")
        return np.broadcast_to(rotation_from_quaternion(self.orientation), (ts.size, 3, 3)).copy()

    @abstractmethod
    def anchored(self, home: ToolPose) -> Path:
        """The absolute path this one describes for a tool at ``home`` (itself when already absolute)."""

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """Constructor arguments, JSON-friendly."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly description: ``{"type": kind, **constructor arguments}``."""
        out = {"type": self.kind, **self.params()}
        if self.orientation is not None:
            out["orientation"] = self.orientation.tolist()
        return out

    def _require_absolute(self) -> None:
        if not self.absolute:
            raise ParameterError(f"{self.kind} path is relative; call anchored(home) before sampling it")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "type")
        return f"{type(self).__name__}({args})"


class _PlanarPath(Path):
    """A path in a plane about a centre; anchoring fixes an ``"auto"`` plane and a missing centre."""

    def __init__(self, plane: str | Sequence[float], center: ArrayLike | None, orientation: ArrayLike | None) -> None:
        super().__init__(orientation)
        self.plane = _plane_value(plane)
        self.center = None if center is None else _vector3("center", center)

    @property
    def absolute(self) -> bool:
        """True once the centre, the plane and the orientation are fixed."""
        return self.center is not None and self.orientation is not None and self.plane != "auto"

    def _home_plane(self, home: ToolPose) -> tuple[FloatArray, FloatArray, str | list[float]]:
        """The plane's axes (u, w) for a tool at ``home``, and the plane to store (``"auto"`` becomes its normal)."""
        u, w = plane_basis(self.plane, home)
        return u, w, (self.plane if self.plane != "auto" else np.cross(u, w).tolist())


class CirclePath(_PlanarPath):
    """A circle, or an arc, in any plane.

    ``p(θ) = center + radius (cos θ u + sin θ w)`` with (u, w) the plane's axes. A full circle
    (``sweep=None``) runs at constant speed, ``θ = start_angle + 2π t / period``; an arc
    (``sweep`` [rad], signed) goes from ``start_angle`` to ``start_angle + sweep`` in ``period``
    seconds with the quintic rest-to-rest time law, then holds.

    Args:
        radius: circle radius [m], > 0.
        period: time of one turn, or of the arc [s], > 0.
        plane: ``"auto"``, ``"xy"``, ``"xz"``, ``"yz"`` or a normal vector (3,).
        center: world centre [m] (3,), or None: the circle passes through the tool's home position
            at t = 0, its centre on the side of the robot's base (so that the circle stays within reach).
        start_angle: θ at t = 0 [rad] (None with ``center=None``: set by the anchoring; else 0).
        sweep: the arc's angle [rad], or None for a full, repeating circle.
        orientation: held tool orientation (quaternion x, y, z, w), or None for the home orientation.
    """

    kind = "circle"

    def __init__(
        self,
        radius: float,
        period: float,
        plane: str | Sequence[float] = "auto",
        center: ArrayLike | None = None,
        start_angle: float | None = None,
        sweep: float | None = None,
        orientation: ArrayLike | None = None,
    ) -> None:
        super().__init__(plane, center, orientation)
        self.radius = positive_scalar("radius", radius, "[m]")
        self.period = positive_scalar("period", period, "[s]")
        self.start_angle = None if start_angle is None else finite_scalar("start_angle", start_angle, "[rad]")
        self.sweep = None if sweep is None else finite_scalar("sweep", sweep, "[rad]")
        if self.sweep == 0.0:
            raise ParameterError("sweep = 0 rad draws nothing; pass a non-zero arc angle, or sweep=None for a circle")

    def _theta(self, ts: FloatArray) -> FloatArray:
        start = 0.0 if self.start_angle is None else self.start_angle
        if self.sweep is None:
            return start + 2.0 * np.pi * ts / self.period
        return start + self.sweep * _smooth_step(ts / self.period)

    def positions(self, t: ArrayLike) -> FloatArray:
        """World positions [m], shape (N, 3); see :meth:`Path.positions`."""
        self._require_absolute()
        ts = sample_times(t)
        u, w = plane_basis(self.plane)
        th = self._theta(ts)[:, None]
        assert self.center is not None
        return self.center + self.radius * (np.cos(th) * u + np.sin(th) * w)

    def anchored(self, home: ToolPose) -> CirclePath:
        """The absolute circle for a tool at ``home``; see the class docstring."""
        u, w, plane = self._home_plane(home)
        normal = np.cross(u, w)
        center, start = self.center, self.start_angle
        if center is None:
            # Pull the centre from the home position towards the base (the world origin) within the plane.
            d = -np.asarray(home.position, dtype=float)
            d -= np.dot(d, normal) * normal
            if np.linalg.norm(d) < 1e-6:
                d = -u
            d /= np.linalg.norm(d)
            center = home.position + self.radius * d
            start = math.atan2(float(np.dot(-d, w)), float(np.dot(-d, u)))
        orientation = self.orientation if self.orientation is not None else rotation_to_quaternion(home.rotation)
        return CirclePath(self.radius, self.period, plane, center, start, self.sweep, orientation)

    def params(self) -> dict[str, Any]:
        """Constructor arguments, JSON-friendly."""
        out: dict[str, Any] = {"radius": self.radius, "period": self.period, "plane": self.plane}
        if self.center is not None:
            out["center"] = self.center.tolist()
        if self.start_angle is not None:
            out["start_angle"] = self.start_angle
        if self.sweep is not None:
            out["sweep"] = self.sweep
        return out


class LissajousPath(_PlanarPath):
    """A Lissajous figure in a plane: ``p = center + a_u sin(2π f_u t + φ_u) u + a_w sin(2π f_w t + φ_w) w``.

    Args:
        amplitude: half-widths ``(a_u, a_w)`` [m], each > 0.
        frequency: ``(f_u, f_w)`` [Hz], each > 0 (``(0.25, 0.5)`` draws a figure eight in 4 s).
        phase: ``(φ_u, φ_w)`` [rad].
        plane: as for :class:`CirclePath`.
        center: world centre [m], or None: the figure passes through the tool's home position at t = 0.
        orientation: held tool orientation (quaternion x, y, z, w), or None for the home orientation.
    """

    kind = "lissajous"

    def __init__(
        self,
        amplitude: Sequence[float] = (0.1, 0.1),
        frequency: Sequence[float] = (0.25, 0.5),
        phase: Sequence[float] = (0.0, 0.0),
        plane: str | Sequence[float] = "auto",
        center: ArrayLike | None = None,
        orientation: ArrayLike | None = None,
    ) -> None:
        super().__init__(plane, center, orientation)
        self.amplitude = [
            positive_scalar(f"amplitude[{i}]", a, "[m]") for i, a in enumerate(self._pair("amplitude", amplitude))
        ]
        self.frequency = [
            positive_scalar(f"frequency[{i}]", f, "[Hz]") for i, f in enumerate(self._pair("frequency", frequency))
        ]
        self.phase = [finite_scalar(f"phase[{i}]", p, "[rad]") for i, p in enumerate(self._pair("phase", phase))]

    @staticmethod
    def _pair(name: str, value: Any) -> list[Any]:
        items = list(np.atleast_1d(np.asarray(value, dtype=object)))
        if len(items) == 1:
            items = items * 2
        if len(items) != 2:
            raise ParameterError(f"{name} = {value!r} must be one value or two (along u and w)")
        return items

    def _offsets(self, ts: FloatArray) -> FloatArray:
        u, w = plane_basis(self.plane)
        (au, aw), (fu, fw), (pu, pw) = self.amplitude, self.frequency, self.phase
        su = au * np.sin(2.0 * np.pi * fu * ts + pu)
        sw = aw * np.sin(2.0 * np.pi * fw * ts + pw)
        return su[:, None] * u + sw[:, None] * w

    def positions(self, t: ArrayLike) -> FloatArray:
        """World positions [m], shape (N, 3); see :meth:`Path.positions`."""
        self._require_absolute()
        assert self.center is not None
        return self.center + self._offsets(sample_times(t))

    def anchored(self, home: ToolPose) -> LissajousPath:
        """The absolute figure for a tool at ``home``; see the class docstring."""
        _, _, plane = self._home_plane(home)
        fixed = LissajousPath(self.amplitude, self.frequency, self.phase, plane, np.zeros(3), [0, 0, 0, 1])
        center = self.center if self.center is not None else home.position - fixed._offsets(np.zeros(1))[0]
        orientation = self.orientation if self.orientation is not None else rotation_to_quaternion(home.rotation)
        return LissajousPath(self.amplitude, self.frequency, self.phase, plane, center, orientation)

    def params(self) -> dict[str, Any]:
        """Constructor arguments, JSON-friendly."""
        out: dict[str, Any] = {
            "amplitude": self.amplitude,
            "frequency": self.frequency,
            "phase": self.phase,
            "plane": self.plane,
        }
        if self.center is not None:
            out["center"] = self.center.tolist()
        return out


class LinePath(Path):
    """Straight segments through waypoints with the quintic rest-to-rest time law on each.

    The tool stops at every waypoint (zero velocity and acceleration there); before ``times[0]``
    it holds the first waypoint, after ``times[-1]`` the last.

    Args:
        waypoints: positions [m], shape (K, 3), K >= 2; world positions, or offsets from the tool's
            home position when ``relative``.
        times: waypoint times [s], shape (K,), strictly increasing, ``times[0] >= 0``.
        relative: the waypoints are offsets from the home position (anchoring adds it).
        orientation: held tool orientation (quaternion x, y, z, w), or None for the home orientation.
    """

    kind = "line"

    def __init__(
        self,
        waypoints: ArrayLike,
        times: ArrayLike,
        relative: bool = False,
        orientation: ArrayLike | None = None,
    ) -> None:
        super().__init__(orientation)
        wp = np.asarray(waypoints, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2:
            raise ShapeError("waypoints", (-1, 3), wp.shape, "pass at least two rows x, y, z [m]")
        if not np.all(np.isfinite(wp)):
            raise NonFiniteError("waypoints", wp)
        tm = _increasing_times("times", times, "waypoint", "sort the waypoints by time")
        if tm.shape != (wp.shape[0],):
            raise ShapeError("times", (wp.shape[0],), tm.shape, "pass one time [s] per waypoint")
        self.waypoints = wp
        self.times = tm
        self.relative = bool(relative)

    @property
    def absolute(self) -> bool:
        """True once the waypoints are world positions and the orientation is fixed."""
        return not self.relative and self.orientation is not None

    def positions(self, t: ArrayLike) -> FloatArray:
        """World positions [m], shape (N, 3); see :meth:`Path.positions`."""
        self._require_absolute()
        ts = sample_times(t)
        k = np.clip(np.searchsorted(self.times, ts, side="right") - 1, 0, self.times.size - 2)
        s = _smooth_step((ts - self.times[k]) / (self.times[k + 1] - self.times[k]))[:, None]
        return self.waypoints[k] + s * (self.waypoints[k + 1] - self.waypoints[k])

    def anchored(self, home: ToolPose) -> LinePath:
        """The absolute path for a tool at ``home``; see the class docstring."""
        wp = self.waypoints + home.position if self.relative else self.waypoints
        orientation = self.orientation if self.orientation is not None else rotation_to_quaternion(home.rotation)
        return LinePath(wp, self.times, False, orientation)

    def params(self) -> dict[str, Any]:
        """Constructor arguments, JSON-friendly."""
        return {"waypoints": self.waypoints.tolist(), "times": self.times.tolist(), "relative": self.relative}


class SampledPath(Path):
    """Poses read from samples (a file): a C2 cubic spline through the positions, a C2 rotation spline.

    Before the first sample the path holds the first pose, after the last one the last pose. Its
    description (:meth:`Path.to_dict`) holds the samples themselves: a result stays readable without the file.

    Args:
        times: sample times [s], shape (K,), strictly increasing, K >= 2, ``times[0] >= 0``.
        positions: world positions [m], shape (K, 3).
        quaternions: orientations (x, y, z, w), shape (K, 4), or None to hold the home orientation.
        source: where the samples came from (a file name), for descriptions.
    """

    kind = "samples"

    def __init__(
        self, times: ArrayLike, positions: ArrayLike, quaternions: ArrayLike | None = None, source: str = ""
    ) -> None:
        super().__init__(None)
        tm = _increasing_times("sample times", times, "row", "sort the rows and drop duplicates")
        pos = np.asarray(positions, dtype=np.float64)
        if tm.size < 2:
            raise ParameterError(f"a sampled path needs at least 2 samples, got {tm.size}; add rows")
        if pos.shape != (tm.size, 3):
            raise ShapeError("positions", (tm.size, 3), pos.shape, "pass one row x, y, z [m] per time")
        if not np.all(np.isfinite(pos)):
            raise ParameterError("the sampled path holds NaN or inf; every coordinate must be finite")
        self.times, self.samples, self.source = tm, pos, str(source)
        self.quaternions: FloatArray | None = None
        if quaternions is not None:
            quat = np.asarray(quaternions, dtype=np.float64)
            if quat.shape != (tm.size, 4) or not np.all(np.isfinite(quat)):
                raise ShapeError(
                    "quaternions", (tm.size, 4), quat.shape, "pass one finite quaternion x, y, z, w per row"
                )
            norms = np.linalg.norm(quat, axis=1)
            if np.any(np.abs(norms - 1.0) > 1e-3):
                k = int(np.argmax(np.abs(norms - 1.0)))
                raise ParameterError(
                    f"quaternion of row {k + 1} has norm {norms[k]:.6g}; rotation quaternions (x, y, z, w) have norm 1"
                )
            self.quaternions = quat / norms[:, None]
        from scipy.interpolate import CubicSpline

        self._spline = CubicSpline(tm, pos, axis=0)
        self._rotations: Any = None
        if self.quaternions is not None:
            from scipy.spatial.transform import Rotation, RotationSpline

            self._rotations = RotationSpline(tm, Rotation.from_quat(self.quaternions))

    @property
    def absolute(self) -> bool:
        """True when the samples carry orientations or the held orientation is fixed."""
        return self.quaternions is not None or self.orientation is not None

    def positions(self, t: ArrayLike) -> FloatArray:
        """World positions [m], shape (N, 3); see :meth:`Path.positions`."""
        ts = np.clip(sample_times(t), self.times[0], self.times[-1])
        return np.asarray(self._spline(ts))

    def rotations(self, t: ArrayLike) -> FloatArray:
        """World rotation matrices, shape (N, 3, 3); see :meth:`Path.rotations`."""
        if self._rotations is None:
            return super().rotations(t)
        ts = np.clip(sample_times(t), self.times[0], self.times[-1])
        return np.asarray(self._rotations(ts).as_matrix())

    def anchored(self, home: ToolPose) -> SampledPath:
        """This path with the home orientation held when the samples carry none."""
        if self.absolute:
            return self
        out = SampledPath(self.times, self.samples, None, self.source)
        out.orientation = rotation_to_quaternion(home.rotation)
        return out

    def params(self) -> dict[str, Any]:
        """Constructor arguments, JSON-friendly."""
        out: dict[str, Any] = {"times": self.times.tolist(), "positions": self.samples.tolist()}
        if self.quaternions is not None:
            out["quaternions"] = self.quaternions.tolist()
        if self.source:
            out["source"] = self.source
        return out


#: Path kind -> class (the layout of ``Path.to_dict()``).
PATH_KINDS: dict[str, type[Path]] = {c.kind: c for c in (CirclePath, LissajousPath, LinePath, SampledPath)}


def path_from_dict(data: dict[str, Any]) -> Path:
    """Rebuild a path from :meth:`Path.to_dict`'s output.

    Raises:
        ParameterError: the type is unknown or an argument is not the path's.
    """
    if not isinstance(data, dict) or "type" not in data:
        raise ParameterError(f"path = {data!r} must be a mapping with a 'type' key, e.g. {{'type': 'circle', ...}}")
    kind = data["type"]
    if kind not in PATH_KINDS:
        raise ParameterError(f"path type {kind!r} is unknown; valid types: {', '.join(PATH_KINDS)}")
    args = {k: v for k, v in data.items() if k != "type"}
    orientation = args.pop("orientation", None)
    cls = PATH_KINDS[kind]
    import inspect

    valid = set(inspect.signature(cls).parameters)
    unknown = sorted(set(args) - valid)
    if unknown:
        raise ParameterError(
            f"unknown {kind} path argument(s) {', '.join(unknown)}; valid: {', '.join(sorted(valid - {'orientation'}))}"
        )
    path = cls(**args)
    if orientation is not None:
        path.orientation = _quaternion("orientation", orientation)
    return path

"""The replay scene: robots, reference ghosts or markers, trails and their animation.

A :class:`ReplayScene` turns one or more :class:`~fnftsm.Result` objects into Meshcat commands
sent to any ``meshcat.Visualizer``: the in-process recorder (:mod:`fnftsm.replay.recorder`,
no server) or a live server (:mod:`fnftsm.replay.live`). Scene layout under ``/meshcat``::

    /meshcat/<key>                  one group per result, translated by its offset along x
    /meshcat/<key>/robot/<geom>     the simulated robot, following q(t)
    /meshcat/<key>/reference/<geom> the reference: a translucent ghost following q_ref(t),
                                    or one end-effector marker ("markers" style)
    /meshcat/<key>/trail            the reference end-effector path, as a line
    /meshcat/<key>/target           a tool-path run's target path (fnftsm.task), as a dark line
    /meshcat/<key>/tool             the tool's actual trace (forward kinematics of q), in the run's colour

``<key>`` is derived from the result's label (letters, digits, ``_`` and ``-``), unique in the scene.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm.dynamics import RobotModel, rebuild_robot
from fnftsm.dynamics import visual as vz
from fnftsm.errors import FnftsmError, FnftsmWarning, ParameterError
from fnftsm.figures.base import DEFAULT_COLORS
from fnftsm.replay.resample import frame_times, resample_configurations
from fnftsm.result import Result

__all__ = [
    "DEFAULT_COLORS",
    "REFERENCE_STYLES",
    "ReplayGeometryWarning",
    "ReplayScene",
    "ReplaySizeWarning",
    "ReplayWarning",
    "parse_color",
]

FloatArray = NDArray[np.float64]

#: Ways of drawing the reference.
REFERENCE_STYLES: tuple[str, ...] = ("ghost", "markers")

#: Opacity of reference ghosts and of markers.
GHOST_OPACITY = 0.3
MARKER_OPACITY = 0.85

#: Estimated size of one animated node at one frame in the HTML file [bytes]: a position key
#: (3 float32) and a quaternion key (4 float32) in msgpack, ~67 bytes, times 4/3 for base64.
BYTES_PER_NODE_FRAME = 92

#: At most this many points in a trail line (longer paths are subsampled).
_MAX_TRAIL_POINTS = 2000

#: Vertical field of view of meshcat's default camera [deg].
_CAMERA_FOV_DEG = 75.0


class ReplayWarning(FnftsmWarning):
    """Base class of the replay warnings (the exceptions are fnftsm's own, from :mod:`fnftsm.errors`)."""


class ReplayGeometryWarning(ReplayWarning):
    """Some robot geometry could not be drawn as asked; a fallback (collision meshes, primitives) is used."""


class ReplaySizeWarning(ReplayWarning):
    """A replay is larger than the soft size limit; it was decimated (or kept, when forced)."""


def parse_color(color: Any) -> tuple[float, float, float]:
    """An RGB triple in [0, 1] from "#rrggbb", an int 0xRRGGBB or a sequence of 3 floats in [0, 1].

    Raises:
        ParameterError: the colour has another form.
    """
    if isinstance(color, str):
        m = re.fullmatch(r"#?([0-9a-fA-F]{6})", color.strip())
        if m:
            value = int(m.group(1), 16)
            return ((value >> 16) / 255.0, ((value >> 8) & 0xFF) / 255.0, (value & 0xFF) / 255.0)
    elif isinstance(color, (int, np.integer)) and not isinstance(color, bool) and 0 <= int(color) <= 0xFFFFFF:
        value = int(color)
        return ((value >> 16) / 255.0, ((value >> 8) & 0xFF) / 255.0, (value & 0xFF) / 255.0)
    else:
        try:
            arr = np.asarray(color, dtype=float)
        except (TypeError, ValueError):
            arr = np.empty(0)
        if arr.shape in {(3,), (4,)} and np.all(np.isfinite(arr)) and np.all((arr >= 0) & (arr <= 1)):
            return (float(arr[0]), float(arr[1]), float(arr[2]))
    raise ParameterError(
        f"color {color!r} is not a colour; pass '#rrggbb', an int 0xRRGGBB or (r, g, b) with components in [0, 1]"
    )


def _hex(rgb: Sequence[float]) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in rgb[:3])


def _slug(text: str) -> str:
    slug = re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_")
    return slug[:40] or "result"


@dataclass
class _Track:
    """One set of geometry objects animated from one joint trajectory (q or q_ref)."""

    geometry: Any
    load: vz.GeometryLoad
    source: str  # "q" or "q_ref"
    scales: FloatArray = field(default_factory=lambda: np.ones((0, 3)))


@dataclass
class _Entry:
    """One result in the scene."""

    result: Result
    robot: RobotModel
    label: str
    key: str
    color: tuple[float, float, float]
    offset: FloatArray
    ee_frame: str
    geometry_kind: str = ""
    reference_kind: str = ""
    tracks: list[_Track] = field(default_factory=list)


class ReplayScene:
    """The scene of a replay of one or more results; see the module docstring for its layout.

    Construction validates the input and rebuilds robots; nothing talks to Meshcat until
    :meth:`load` (geometry, trails, camera) and :meth:`animate` (the animation clip).

    Several results share one clock: frame k of every robot shows time ``t0 + k / fps`` with
    ``t0`` the earliest start; a shorter run holds its last pose. Results are placed side by
    side along the world x axis, ``spacing`` apart, centred on x = 0, so that robots (of the same
    or of different models) do not overlap; the camera looks at the row from the front (-y),
    which shows planar arms moving in the x-z plane (such as the paper's) face on.

    Args:
        results: the results to show.
        robots: None to rebuild each robot from ``metadata["robot_spec"]``; one
            :class:`~fnftsm.RobotModel` for all results; or one per result (None entries rebuilt).
        labels: display names; default ``metadata["label"]``, else "robot controller".
        colors: one colour per result (see :func:`parse_color`); default :data:`DEFAULT_COLORS`.
        show_reference: draw the reference (ghost or markers, and the end-effector trail).
        reference_style: ``"ghost"`` (a translucent robot at q_ref) or ``"markers"`` (a sphere at
            the reference end-effector position).
        spacing: distance between neighbouring results along x [m]; default 2.2 times the
            largest robot reach.
        ee_frame: frame drawn by markers and trails; default each robot's last frame.

    Raises:
        ParameterError: bad arguments, or a robot that cannot be rebuilt (the message says to
            pass ``robots=``).
    """

    def __init__(
        self,
        results: Result | Sequence[Result],
        *,
        robots: RobotModel | Sequence[RobotModel | None] | None = None,
        labels: Sequence[str] | None = None,
        colors: Sequence[Any] | None = None,
        show_reference: bool = True,
        reference_style: str = "ghost",
        spacing: float | None = None,
        ee_frame: str | None = None,
    ) -> None:
        items = _as_results(results)
        n = len(items)
        if reference_style not in REFERENCE_STYLES:
            raise ParameterError(
                f"reference_style = {reference_style!r} is unknown; valid styles are {', '.join(REFERENCE_STYLES)}"
            )
        self.show_reference = bool(show_reference)
        self.reference_style = reference_style
        robot_list = _robots_for(items, robots)
        label_list = _labels_for(items, labels)
        color_list = _colors_for(n, colors)
        reach = max(vz.robot_reach(r) for r in robot_list)
        if spacing is None:
            spacing = 2.2 * reach
        elif not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing >= 0):
            raise ParameterError(f"spacing = {spacing!r} m must be a finite number >= 0")
        self.spacing = float(spacing)
        self.reach = reach
        keys: list[str] = []
        self.entries: list[_Entry] = []
        for i, (res, robot, label, color) in enumerate(zip(items, robot_list, label_list, color_list, strict=True)):
            res = _finite_part(i, res, label)
            key = _slug(label)
            base, k = key, 2
            while key in keys:
                key, k = f"{base}_{k}", k + 1
            keys.append(key)
            frame = robot.end_effector_frame() if ee_frame is None else ee_frame
            robot.frame_id(frame)  # raises a ParameterError listing the frames when unknown
            offset = np.array([(i - (n - 1) / 2.0) * self.spacing, 0.0, 0.0])
            self.entries.append(_Entry(res, robot, label, key, color, offset, frame))
        self.t0 = min(float(e.result.t[0]) for e in self.entries)
        self.t1 = max(float(e.result.t[-1]) for e in self.entries)
        self.warnings: list[str] = []

    # ------------------------------------------------------------------ facts
    @property
    def duration(self) -> float:
        """Time span shown [s]: from the earliest start to the latest end of the results."""
        return self.t1 - self.t0

    @property
    def animated_nodes(self) -> int:
        """Number of scene nodes that move (known after :meth:`load`)."""
        return sum(sum(not s for s in tr.load.static) for e in self.entries for tr in e.tracks)

    def info(self, fps: float | None = None, n_frames: int | None = None) -> dict[str, Any]:
        """A JSON-friendly description of the scene (embedded in recorded files)."""
        return {
            "format": "fnftsm-replay/1",
            "t0": self.t0,
            "duration": self.duration,
            "fps": fps,
            "frames": n_frames,
            "reference_style": self.reference_style if self.show_reference else None,
            "results": [
                {
                    "key": e.key,
                    "path": f"/meshcat/{e.key}",
                    "label": e.label,
                    "robot": e.robot.name,
                    "controller": e.result.metadata.get("controller"),
                    "status": e.result.metadata.get("status"),
                    "color": _hex(e.color),
                    "offset": e.offset.tolist(),
                    "geometry": e.geometry_kind,
                    "reference": e.reference_kind,
                    "t0": float(e.result.t[0]),
                    "t1": float(e.result.t[-1]),
                }
                for e in self.entries
            ],
        }

    def info_json(self, fps: float | None = None, n_frames: int | None = None) -> str:
        """:meth:`info` as JSON safe to embed in a ``<script>`` element."""
        return json.dumps(self.info(fps, n_frames)).replace("<", "\\u003c")

    # ------------------------------------------------------------------ geometry
    def load(self, vis: Any) -> None:
        """Send geometry, trails and the camera to ``vis``; warns (ReplayGeometryWarning) on fallbacks."""
        meshcat = vz.import_meshcat()
        tf = meshcat.transformations
        for e in self.entries:
            vis[e.key].set_transform(tf.translation_matrix(e.offset))
            e.tracks = []
            track, e.geometry_kind = self._load_robot(vis, e)
            e.tracks.append(track)
            if self.show_reference:
                track, e.reference_kind = self._load_reference(vis, e)
                e.tracks.append(track)
                self._load_trail(vis, e)
            self._load_task_lines(vis, e)
            for tr in e.tracks:
                first = resample_configurations(e.robot, e.result.t, getattr(e.result, tr.source), e.result.t[:1])
                pos, quat = vz.geometry_poses(e.robot, tr.geometry, first)
                for j, (path, index) in enumerate(zip(tr.load.paths, tr.load.indices, strict=True)):
                    vis[path].set_transform(node_matrix(pos[0, index], quat[0, index], tr.scales[j]))
        self._set_camera(vis)

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        warnings.warn(message, ReplayGeometryWarning, stacklevel=4)

    def _load_robot(self, vis: Any, e: _Entry) -> tuple[_Track, str]:
        root = f"{e.key}/robot"
        candidates = [("visual", e.robot.visual_model), ("collision", e.robot.collision_model)]
        for kind, geom in candidates:
            if geom is None or len(geom.geometryObjects) == 0:
                continue
            load = vz.load_geometry(vis, e.robot, geom, root)
            if load.paths:
                if load.failures:
                    self._warn(
                        f"{e.label}: {len(load.failures)} {kind} geometry object(s) of robot {e.robot.name!r} could "
                        f"not be drawn and are left out: {'; '.join(load.failures)}"
                    )
                if kind != "visual":
                    self._warn(
                        f"{e.label}: robot {e.robot.name!r} has no usable visual geometry; drawing its collision "
                        "geometry instead"
                    )
                return _track(geom, load, "q"), kind
        self._warn(
            f"{e.label}: robot {e.robot.name!r} has no usable geometry (mesh files missing, or loaded with "
            "geometry=False); drawing a stick figure. To see its meshes, pass robots=[load_robot(..., "
            "package_dirs=[...])] with the mesh directories"
        )
        geom = vz.stick_geometry(e.robot)
        load = vz.load_geometry(vis, e.robot, geom, root, color=e.color)
        return _track(geom, load, "q"), "stick"

    def _load_reference(self, vis: Any, e: _Entry) -> tuple[_Track, str]:
        root = f"{e.key}/reference"
        if self.reference_style == "markers":
            radius = max(0.015, 0.03 * vz.robot_reach(e.robot))
            geom = vz.marker_geometry(e.robot, e.ee_frame, radius=radius)
            load = vz.load_geometry(vis, e.robot, geom, root, color=e.color, opacity=MARKER_OPACITY)
            return _track(geom, load, "q_ref"), "marker"
        visual, collision = e.robot.visual_model, e.robot.collision_model
        candidates: list[tuple[str, Any]] = []
        if (
            getattr(vis.window, "shared_meshes", None) is not None
            and visual is not None
            and len(visual.geometryObjects)
        ):
            # A recording clones the robot's own meshes for the ghost (sent once, recoloured in the page).
            candidates.append(("visual", visual))
        # DAE meshes ignore colours: prefer a model that takes them, else Pinocchio's triangles.
        if visual is not None and len(visual.geometryObjects) and all(map(vz.is_colourable, visual.geometryObjects)):
            candidates.append(("visual", visual))
        if collision is not None and len(collision.geometryObjects):
            candidates.append(("collision", collision))
        if visual is not None and len(visual.geometryObjects):
            candidates.append(("visual", visual))
        for kind, geom in candidates:
            load = vz.load_geometry(vis, e.robot, geom, root, color=e.color, opacity=GHOST_OPACITY)
            if load.paths:
                return _track(geom, load, "q_ref"), f"ghost-{kind}"
        geom = vz.stick_geometry(e.robot)
        load = vz.load_geometry(vis, e.robot, geom, root, color=e.color, opacity=GHOST_OPACITY)
        return _track(geom, load, "q_ref"), "ghost-stick"

    def _load_trail(self, vis: Any, e: _Entry) -> None:
        q = e.result.q_ref[_trail_samples(e.result.n_samples)]
        _draw_line(vis, f"{e.key}/trail", vz.frame_positions(e.robot, q, e.ee_frame), vz._rgb_int(e.color))

    def _load_task_lines(self, vis: Any, e: _Entry) -> None:
        """A tool-path run: its target path (dark line) and the tool's trace through forward kinematics."""
        from fnftsm.task.metrics import task_path

        found = task_path(e.result)
        if found is None:
            return
        path, frame, _ = found
        index = _trail_samples(e.result.n_samples)
        _draw_line(vis, f"{e.key}/target", path.positions(e.result.t[index]), 0x222222)
        tool = vz.frame_positions(e.robot, e.result.q[index], frame)
        _draw_line(vis, f"{e.key}/tool", tool, vz._rgb_int(e.color))

    def _camera(self) -> tuple[FloatArray, FloatArray]:
        """Camera position and target in world coordinates [m], framing every robot from the front (-y)."""
        n = len(self.entries)
        half_width = 0.5 * (n - 1) * self.spacing + 0.8 * self.reach
        target = np.array([0.0, 0.0, 0.3 * self.reach])
        tan = math.tan(math.radians(_CAMERA_FOV_DEG / 2.0))
        # Fit the row's width for an aspect ratio of at least 1.3 and the arms' height.
        distance = 1.3 * max(half_width / (1.3 * tan), 0.9 * self.reach / tan)
        direction = np.array([0.2, -1.0, 0.45])
        return target + distance * direction / np.linalg.norm(direction), target

    def camera_target(self) -> list[float]:
        """Orbit target of the camera in three.js coordinates (x, z, -y) [m]."""
        _, target = self._camera()
        return [float(target[0]), float(target[2]), float(-target[1])]

    def _set_camera(self, vis: Any) -> None:
        position, _ = self._camera()
        # The camera lives in meshcat's y-up "rotated" frame: world (x, y, z) -> (x, z, -y).
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(position[0]), float(position[2]), float(-position[1])]
        )

    # ------------------------------------------------------------------ animation
    def sample(self, fps: float) -> tuple[FloatArray, list[tuple[str, FloatArray, FloatArray, FloatArray]]]:
        """Poses of every moving node on the frame grid.

        Args:
            fps: frame rate [1/s].

        Returns:
            ``(times, nodes)``: frame times [s], shape (M,), and for each moving node its scene
            path, positions (M, 3) [m], quaternions (M, 4) in (x, y, z, w) order and mesh scale (3,).
        """
        times = frame_times(self.t0, self.t1, fps)
        nodes: list[tuple[str, FloatArray, FloatArray, FloatArray]] = []
        for e in self.entries:
            for tr in e.tracks:
                qs = resample_configurations(e.robot, e.result.t, getattr(e.result, tr.source), times)
                pos, quat = vz.geometry_poses(e.robot, tr.geometry, qs)
                for j, (path, index, static) in enumerate(
                    zip(tr.load.paths, tr.load.indices, tr.load.static, strict=True)
                ):
                    if not static:
                        nodes.append((path, pos[:, index], quat[:, index], tr.scales[j]))
        return times, nodes

    def animate(self, vis: Any, fps: float, *, play: bool = True) -> int:
        """Send the animation clip (one track pair per moving node) to ``vis``.

        Keyframes are the integer frames 0, 1, ..., M-1 (strictly increasing, none repeated) of a
        clip at ``fps``, so the clip lasts ``(M - 1) / fps`` seconds. Values are plain Python
        floats (numpy float32 scalars are rejected by msgpack under numpy 2).

        Args:
            vis: the visualizer.
            fps: frame rate [1/s].
            play: start playing when the page opens.

        Returns:
            The number of frames M.
        """
        meshcat = vz.import_meshcat()
        anim_mod = meshcat.animation
        times, nodes = self.sample(fps)
        n_frames = int(times.size)
        if n_frames < 2 or not nodes:
            return n_frames
        frames = list(range(n_frames))
        animation = anim_mod.Animation(default_framerate=fps)
        for path, pos, quat, _scale in nodes:
            clip = anim_mod.AnimationClip(fps=float(fps), name="default")
            clip.tracks["position"] = anim_mod.AnimationTrack(
                "position", "vector3", frames=frames, values=np.asarray(pos, dtype=np.float64).tolist()
            )
            clip.tracks["quaternion"] = anim_mod.AnimationTrack(
                "quaternion", "quaternion", frames=frames, values=np.asarray(quat, dtype=np.float64).tolist()
            )
            animation.clips[vis[path].path] = clip
        vis.set_animation(animation, play=play, repetitions=1)
        return n_frames


def _trail_samples(n: int) -> NDArray[np.int64]:
    """Indices of at most about :data:`_MAX_TRAIL_POINTS` of ``n`` samples, evenly spaced, the last one included."""
    step = max(1, math.ceil(n / _MAX_TRAIL_POINTS))
    return np.unique(np.r_[np.arange(0, n, step), n - 1])


def _draw_line(vis: Any, path: str, points: FloatArray, color: int) -> None:
    """A polyline through ``points`` (K, 3) [m] at ``path`` (nothing for fewer than 2 points)."""
    if points.shape[0] < 2:
        return
    mg = vz.import_meshcat().geometry
    material = mg.LineBasicMaterial(color=color, linewidth=2.0)
    vis[path].set_object(mg.Line(mg.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32)), material))


def _track(geom: Any, load: vz.GeometryLoad, source: str) -> _Track:
    scales = vz.geometry_scales(geom)[load.indices] if load.indices else np.ones((0, 3))
    for j, baked in enumerate(load.baked_scale):
        if baked:
            scales[j] = 1.0
    return _Track(geom, load, source, scales)


def node_matrix(position: FloatArray, quat_xyzw: FloatArray, scale: FloatArray) -> FloatArray:
    """Homogeneous matrix (float64) from a position, an (x, y, z, w) quaternion and a mesh scale."""
    x, y, z, w = (float(c) for c in quat_xyzw)
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    out = np.eye(4)
    out[:3, :3] = rot * np.asarray(scale, dtype=np.float64)[None, :]
    out[:3, 3] = position
    return out


# ------------------------------------------------------------------ argument handling


def _as_results(results: Any) -> list[Result]:
    if isinstance(results, Result):
        return [results]
    if isinstance(results, (str, bytes)) or not isinstance(results, Sequence):
        raise ParameterError(
            f"results must be a Result or a sequence of Results, got {type(results).__name__}; "
            "load saved runs with Result.load(path)"
        )
    items = list(results)
    if not items:
        raise ParameterError("results is empty; pass at least one Result")
    for i, r in enumerate(items):
        if not isinstance(r, Result):
            raise ParameterError(
                f"results[{i}] is a {type(r).__name__}, not a Result; load saved runs with Result.load(path)"
            )
    return items


def _finite_part(i: int, res: Result, label: str) -> Result:
    """The result up to its last sample with finite q and q_ref (a diverged run may end in NaN)."""
    finite = np.isfinite(res.q).all(axis=1) & np.isfinite(res.q_ref).all(axis=1)
    if finite.all():
        return res
    first_bad = int(np.flatnonzero(~finite)[0])
    if first_bad == 0:
        raise ParameterError(
            f"results[{i}] ({label}) has NaN or inf in q or q_ref from its first sample (t = {float(res.t[0]):.6g} s); "
            "there is nothing to replay"
        )
    warnings.warn(
        f"{label}: q or q_ref is NaN or inf from t = {float(res.t[first_bad]):.6g} s on (a diverged run?); "
        f"the replay stops at t = {float(res.t[first_bad - 1]):.6g} s",
        ReplayWarning,
        stacklevel=4,
    )
    return res.truncated(first_bad)


def _robots_for(items: list[Result], robots: Any) -> list[RobotModel]:
    n = len(items)
    if robots is None:
        given: list[RobotModel | None] = [None] * n
    elif isinstance(robots, RobotModel):
        given = [robots] * n
    elif isinstance(robots, Sequence) and not isinstance(robots, (str, bytes)):
        given = list(robots)
        if len(given) != n:
            raise ParameterError(f"robots has {len(given)} entries for {n} results; pass one RobotModel per result")
        for i, r in enumerate(given):
            if r is not None and not isinstance(r, RobotModel):
                raise ParameterError(
                    f"robots[{i}] is a {type(r).__name__}; pass a RobotModel (fnftsm.load_robot) or None"
                )
    else:
        raise ParameterError(f"robots must be None, a RobotModel or a sequence of them, got {type(robots).__name__}")
    cache: dict[str, RobotModel] = {}
    out: list[RobotModel] = []
    for i, (res, robot) in enumerate(zip(items, given, strict=True)):
        if robot is None:
            robot = _rebuild(i, res, cache)
        if robot.nq != res.nq or robot.nv != res.nv:
            raise ParameterError(
                f"results[{i}] has nq = {res.nq}, nv = {res.nv} but its robot {robot.name!r} has nq = {robot.nq}, "
                f"nv = {robot.nv}; pass the robot the run was simulated with (robots=[...])"
            )
        out.append(robot)
    return out


def _rebuild(i: int, res: Result, cache: dict[str, RobotModel]) -> RobotModel:
    spec = res.metadata.get("robot_spec")
    if not isinstance(spec, dict) or "robot" not in spec:
        raise ParameterError(
            f"results[{i}] has no usable metadata['robot_spec'] (got {spec!r}), so its robot cannot be rebuilt; "
            "pass robots=[fnftsm.load_robot(...), ...] (one RobotModel per result)"
        )
    key = json.dumps(spec, sort_keys=True)
    if key not in cache:
        try:
            cache[key] = rebuild_robot(spec, geometry=True)
        except (FnftsmError, KeyError, TypeError, ValueError, OSError) as exc:
            raise ParameterError(
                f"results[{i}]: cannot rebuild its robot from metadata['robot_spec'] = {spec!r}: {exc}; "
                "pass robots=[fnftsm.load_robot(...), ...] (one RobotModel per result)"
            ) from exc
    return cache[key]


def _labels_for(items: list[Result], labels: Sequence[str] | None) -> list[str]:
    if labels is not None:
        if isinstance(labels, str) or len(labels) != len(items):
            raise ParameterError(f"labels must be a list of {len(items)} strings (one per result), got {labels!r}")
        return [str(x) for x in labels]
    out = []
    for i, r in enumerate(items):
        md = r.metadata
        if md.get("label"):
            out.append(str(md["label"]))
        elif md.get("robot") or md.get("controller"):
            out.append(" ".join(str(md[k]) for k in ("robot", "controller") if md.get(k)))
        else:
            out.append(f"result {i}")
    return out


def _colors_for(n: int, colors: Sequence[Any] | None) -> list[tuple[float, float, float]]:
    if colors is None:
        return [parse_color(DEFAULT_COLORS[i % len(DEFAULT_COLORS)]) for i in range(n)]
    if isinstance(colors, str) or len(colors) != n:
        raise ParameterError(f"colors must be a list of {n} colours (one per result), got {colors!r}")
    return [parse_color(c) for c in colors]

"""Pinocchio's visualization glue for replays: geometry placements and Meshcat objects.

This module keeps the rule "only :mod:`fnftsm.dynamics` imports Pinocchio" true for the replay
feature (:mod:`fnftsm.replay`): it turns a :class:`~fnftsm.dynamics.RobotModel`'s geometry into
Meshcat scene objects (through :class:`pinocchio.visualize.MeshcatVisualizer`) and computes the
world placement of every geometry object along a trajectory (``pin.updateGeometryPlacements``).

Meshcat is imported inside the functions that need it, so ``import fnftsm.dynamics`` does not
load it. Nothing here talks to a Meshcat server by itself: the functions write into whatever
``meshcat.Visualizer`` they are given (a live one, or the in-process recorder of
:mod:`fnftsm.replay.recorder`).
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from fnftsm.dynamics.robot import RobotModel
from fnftsm.errors import FnftsmError

__all__ = [
    "GeometryLoad",
    "frame_positions",
    "geometry_poses",
    "geometry_scales",
    "import_meshcat",
    "is_colourable",
    "load_geometry",
    "marker_geometry",
    "robot_reach",
    "stick_geometry",
]

FloatArray = NDArray[np.float64]

#: Mesh formats whose colour Meshcat can override (DAE files keep their own materials).
_COLOURABLE_MESH_SUFFIXES = {".stl", ".obj"}


def import_meshcat() -> Any:
    """Import and return the ``meshcat`` module, with an install hint when it is missing.

    Raises:
        FnftsmError: meshcat is not installed.
    """
    try:
        with warnings.catch_warnings():
            # meshcat's server module (imported by meshcat/__init__) uses a pyzmq API deprecated since pyzmq 17.
            warnings.filterwarnings(
                "ignore", message=r"zmq\.eventloop\.ioloop is deprecated", category=DeprecationWarning
            )
            import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.transformations
    except ImportError as exc:  # pragma: no cover - meshcat is a declared dependency
        raise FnftsmError(f"replays need meshcat ({exc}); install it with `pip install 'meshcat>=0.3.2,<0.4'`") from exc
    return meshcat


def _coal() -> Any:
    """The coal collision library Pinocchio is built with (its primitives and BVH meshes)."""
    return importlib.import_module("coal")


def _pinocchio_meshcat() -> Any:
    """Pinocchio's Meshcat visualizer module (imports meshcat)."""
    import_meshcat()
    from pinocchio.visualize import meshcat_visualizer

    return meshcat_visualizer


# --------------------------------------------------------------------------- geometry models


def robot_reach(robot: RobotModel) -> float:
    """A rough reach of the arm [m]: the summed joint and frame offsets along the chain.

    Used to space several robots in one scene and to place the camera; it is an upper bound of
    the distance from the base to any joint origin, not an exact workspace radius.
    """
    model = robot.model
    reach = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints))
    ee = model.frames[model.getFrameId(robot.end_effector_frame())]
    reach += float(np.linalg.norm(ee.placement.translation))
    return max(reach, 0.1)


def _segment_placement(start: FloatArray, end: FloatArray) -> Any:
    """SE3 placing a z-aligned cylinder (coal convention) centred between two points."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / length).toRotationMatrix()
    return pin.SE3(rotation, 0.5 * (start + end))


def stick_geometry(robot: RobotModel, *, radius: float | None = None) -> Any:
    """A primitive "stick figure" of the arm, for robots without usable meshes.

    A sphere sits at every joint origin and a cylinder joins each joint to its children and to
    the end-effector frame. The result is a ``pin.GeometryModel`` of coal primitives, so it goes
    through the same placement code as real geometry.

    Args:
        robot: the robot.
        radius: cylinder radius [m]; default 2 % of :func:`robot_reach` (at least 1 cm).

    Returns:
        A ``pin.GeometryModel``.
    """
    coal = _coal()
    model = robot.model
    r = max(0.01, 0.02 * robot_reach(robot)) if radius is None else float(radius)
    geom = pin.GeometryModel()

    def add(name: str, parent: int, placement: Any, shape: Any) -> None:
        obj = pin.GeometryObject(name, parent, placement, shape)
        geom.addGeometryObject(obj)

    for j in range(1, model.njoints):
        add(f"stick_joint_{j}", j, pin.SE3.Identity(), coal.Sphere(1.5 * r))
        parent = int(model.parents[j])
        offset = np.array(model.jointPlacements[j].translation, dtype=float)
        if np.linalg.norm(offset) > 1e-6:
            add(
                f"stick_link_{j}",
                parent,
                _segment_placement(np.zeros(3), offset),
                coal.Cylinder(r, np.linalg.norm(offset)),
            )
    ee = model.frames[model.getFrameId(robot.end_effector_frame())]
    tip = np.array(ee.placement.translation, dtype=float)
    if np.linalg.norm(tip) > 1e-6:
        add(
            "stick_tool",
            int(ee.parentJoint),
            _segment_placement(np.zeros(3), tip),
            coal.Cylinder(r, np.linalg.norm(tip)),
        )
    return geom


def marker_geometry(robot: RobotModel, frame: str, *, radius: float) -> Any:
    """A single sphere attached to a frame of the robot (an end-effector marker).

    Args:
        robot: the robot.
        frame: name of the frame the marker follows.
        radius: sphere radius [m].

    Returns:
        A ``pin.GeometryModel`` with one sphere.
    """
    coal = _coal()
    model = robot.model
    f = model.frames[robot.frame_id(frame)]
    geom = pin.GeometryModel()
    geom.addGeometryObject(pin.GeometryObject("marker", int(f.parentJoint), pin.SE3(f.placement), coal.Sphere(radius)))
    return geom


def is_colourable(geometry_object: Any) -> bool:
    """True when Meshcat can draw the object in a colour of our choosing.

    Primitives (boxes, cylinders, spheres...) and STL/OBJ meshes take a material; Collada (DAE)
    meshes keep the materials inside the file, whatever colour is asked for.
    """
    path = str(geometry_object.meshPath)
    if path == "" or path.upper() in {"BOX", "SPHERE", "CYLINDER", "CAPSULE", "CONE"}:
        return True
    return Path(path).suffix.lower() in _COLOURABLE_MESH_SUFFIXES


# --------------------------------------------------------------------------- loading into meshcat


@dataclass
class GeometryLoad:
    """What :func:`load_geometry` put into the scene.

    Attributes:
        paths: scene path of each geometry object that was loaded (relative to the visualizer
            root ``/meshcat``), in the order of ``indices``.
        indices: index into ``geometry_model.geometryObjects`` of each loaded object.
        failures: one message per object that could not be loaded.
        static: per loaded object, True when it hangs on the universe (never moves).
        baked_scale: per loaded object, True when it was drawn from Pinocchio's triangles, whose
            vertices already carry the mesh scale (its node transform must not scale again).
    """

    paths: list[str] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    static: list[bool] = field(default_factory=list)
    baked_scale: list[bool] = field(default_factory=list)


def _rgb_int(rgb: Sequence[float]) -> int:
    r, g, b = (round(255 * min(max(float(c), 0.0), 1.0)) for c in rgb[:3])
    return r * 256**2 + g * 256 + b


def load_geometry(
    viewer: Any,
    robot: RobotModel,
    geometry_model: Any,
    root: str,
    *,
    color: Sequence[float] | None = None,
    opacity: float = 1.0,
) -> GeometryLoad:
    """Load every object of a geometry model into a Meshcat visualizer under ``root``.

    Objects go through :meth:`pinocchio.visualize.MeshcatVisualizer.loadViewerGeometryObject`
    (primitives, DAE/STL/OBJ mesh files). When a colour is given, a DAE mesh (which would ignore
    it) is drawn from the triangles Pinocchio already loaded (its coal BVH) instead, so that
    ghosts and per-result colours work for every robot.

    Args:
        viewer: a ``meshcat.Visualizer`` (live or recording).
        robot: the robot the geometry belongs to.
        geometry_model: a ``pin.GeometryModel`` of that robot.
        root: scene path under the visualizer, e.g. ``"ur5_method1/robot"``.
        color: RGB in [0, 1] overriding the file's colours, or None to keep them.
        opacity: opacity in (0, 1] used with ``color``.

    Returns:
        A :class:`GeometryLoad` listing what was loaded and what failed.
    """
    mv = _pinocchio_meshcat()
    meshcat = import_meshcat()
    mg = meshcat.geometry
    # Count what reaches the window: Pinocchio warns and skips what it cannot load, and returns nothing.
    counter = _CountingWindow(viewer.window)
    viewer = meshcat.Visualizer(window=counter)[viewer.path.lower()]
    viz = mv.MeshcatVisualizer(robot.model, None, geometry_model)
    viz.initViewer(viewer=viewer)
    viz.viewerVisualGroupName = root
    rgba = None if color is None else [*map(float, color[:3]), float(opacity)]
    out = GeometryLoad()
    # A recording window draws each mesh once per page and clones it elsewhere (fnftsm.replay.recorder).
    shared: dict[Any, tuple[str, str]] | None = getattr(counter.inner, "shared_meshes", None)
    for index, obj in enumerate(geometry_model.geometryObjects):
        path = f"{root}/{obj.name}"
        key = _mesh_key(obj)
        if shared is not None and key is not None and key in shared:
            source, how = shared[key]
            counter.inner.clone_object(source, viewer[path].path.lower(), rgba)
            out.paths.append(path)
            out.indices.append(index)
            out.static.append(int(obj.parentJoint) == 0)
            out.baked_scale.append(how == "triangles")
            continue
        # With a colour, a DAE mesh would keep its own materials: draw its triangles instead.
        attempts = ["triangles"] if rgba is not None and not is_colourable(obj) else ["pinocchio"]
        if attempts == ["pinocchio"] and _triangles_smaller(obj):
            attempts = ["triangles", "pinocchio"]  # a large DAE/STL text: its triangles in binary are smaller
        if _has_triangles(obj) and "triangles" not in attempts:
            # Pinocchio warns and skips what it cannot load (a mesh file missing or unreadable
            # now); the triangles it loaded with the model are the fallback.
            attempts.append("triangles")
        complaints: list[str] = []
        drawn = ""
        for how in attempts:
            sent = counter.sent
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    if how == "triangles":
                        if not _has_triangles(obj):
                            raise FnftsmError("no triangles were loaded for it")
                        _load_triangles(viewer[path], obj, rgba or [*_mesh_rgb(obj), 1.0], mv, mg)
                    else:
                        viz.loadViewerGeometryObject(obj, pin.GeometryType.VISUAL, rgba)
                except Exception as exc:  # any failure is reported below; the replay goes on
                    complaints.append(f"{type(exc).__name__}: {exc}")
            complaints.extend(str(w.message).replace("\n", " ") for w in caught)
            if counter.sent > sent:
                drawn = how
                break
        if not drawn:
            why = "; ".join(complaints) or "unsupported geometry"
            out.failures.append(f"{obj.name} ({obj.meshPath or type(obj.geometry).__name__}): {why}")
            continue
        out.paths.append(path)
        out.indices.append(index)
        out.static.append(int(obj.parentJoint) == 0)
        out.baked_scale.append(drawn == "triangles")
        if shared is not None and key is not None:
            shared[key] = (viewer[path].path.lower(), drawn)
    return out


def _mesh_key(obj: Any) -> Any:
    """What identifies a mesh across geometry objects and robots: its file and scale (None for primitives)."""
    if not obj.meshPath:
        return None
    return (str(obj.meshPath), tuple(np.round(np.asarray(obj.meshScale, dtype=float), 12).tolist()))


def _triangles_smaller(obj: Any) -> bool:
    """Whether the mesh's triangles (float32 vertices, uint32 faces) take fewer bytes than its file."""
    if not obj.meshPath or not _has_triangles(obj):
        return False
    try:
        size = os.path.getsize(obj.meshPath)
    except OSError:
        return False
    return 12 * (int(obj.geometry.num_vertices) + int(obj.geometry.num_tris)) < size


class _CountingWindow:
    """A meshcat window proxy that counts the commands sent through it."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.sent = 0

    def send(self, command: Any) -> Any:
        self.sent += 1
        return self.inner.send(command)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _has_triangles(obj: Any) -> bool:
    try:
        coal = _coal()
    except ImportError:  # pragma: no cover - Pinocchio wheels ship coal
        return False
    return isinstance(obj.geometry, coal.BVHModelBase) and int(obj.geometry.num_tris) > 0


def _mesh_rgb(obj: Any) -> list[float]:
    return [float(c) for c in np.asarray(obj.meshColor, dtype=float)[:3]]


def _load_triangles(node: Any, obj: Any, rgba: Sequence[float], mv: Any, mg: Any) -> None:
    """Draw a mesh from its coal BVH triangles (vertices already carry the mesh scale)."""
    mesh = mv.loadMesh(obj.geometry)
    material = mg.MeshPhongMaterial(color=_rgb_int(rgba), opacity=float(rgba[3]), transparent=float(rgba[3]) < 1.0)
    node.set_object(mesh, material)


# --------------------------------------------------------------------------- placements


def geometry_scales(geometry_model: Any, *, triangles: Sequence[bool] | None = None) -> FloatArray:
    """Mesh scale of each geometry object, shape (G, 3) (ones where the vertices carry it)."""
    scales = np.array([np.asarray(o.meshScale, dtype=float) for o in geometry_model.geometryObjects]).reshape(-1, 3)
    if triangles is not None:
        scales[np.asarray(triangles, dtype=bool)] = 1.0
    return scales


def geometry_poses(robot: RobotModel, geometry_model: Any, qs: NDArray[np.float64]) -> tuple[FloatArray, FloatArray]:
    """World placement of every geometry object at each configuration.

    Args:
        robot: the robot.
        geometry_model: a ``pin.GeometryModel`` of the robot.
        qs: configurations, shape (N, nq), time-major.

    Returns:
        ``(positions, quaternions)``: positions [m], shape (N, G, 3), and unit quaternions in
        three.js order (x, y, z, w), shape (N, G, 4), made sign-continuous along time so that
        interpolation between frames takes the short way.
    """
    model = robot.model
    data = model.createData()
    gdata = pin.GeometryData(geometry_model)
    qs = np.ascontiguousarray(qs, dtype=np.float64)
    n, g = qs.shape[0], len(geometry_model.geometryObjects)
    pos = np.empty((n, g, 3))
    rot = np.empty((n, g, 3, 3))
    for k in range(n):
        pin.forwardKinematics(model, data, qs[k])
        pin.updateGeometryPlacements(model, data, geometry_model, gdata)
        for i in range(g):
            placement = gdata.oMg[i]
            pos[k, i] = placement.translation
            rot[k, i] = placement.rotation
    quat = _quaternions_xyzw(rot.reshape(-1, 3, 3)).reshape(n, g, 4)
    # q and -q are the same rotation; keep consecutive keyframes in the same hemisphere.
    for k in range(1, n):
        flip = np.einsum("ij,ij->i", quat[k], quat[k - 1]) < 0.0
        quat[k, flip] *= -1.0
    return pos, quat


def _quaternions_xyzw(rot: FloatArray) -> FloatArray:
    """Unit quaternions (x, y, z, w) of rotation matrices, shape (M, 3, 3) -> (M, 4)."""
    out = np.empty((rot.shape[0], 4))
    for m in range(rot.shape[0]):
        out[m] = pin.Quaternion(rot[m]).normalized().coeffs()
    return out


def frame_positions(robot: RobotModel, qs: NDArray[np.float64], frame: str) -> FloatArray:
    """World position of a frame at each configuration [m], shape (N, 3)."""
    model = robot.model
    data = model.createData()
    fid = robot.frame_id(frame)
    qs = np.ascontiguousarray(qs, dtype=np.float64)
    out = np.empty((qs.shape[0], 3))
    for k in range(qs.shape[0]):
        pin.framesForwardKinematics(model, data, qs[k])
        out[k] = data.oMf[fid].translation
    return out

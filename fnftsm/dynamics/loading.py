"""Loading robots: the built-in paper arm, example-robot-data names and URDF files."""

from __future__ import annotations

import contextlib
import fnmatch
import functools
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fnftsm._validation import as_vector
from fnftsm.dynamics.robot import RobotModel, check_model_structure
from fnftsm.dynamics.urdf import URDFScan, mimic_relations, scan_urdf
from fnftsm.dynamics.validity import check_lock_values, check_mimic
from fnftsm.errors import (
    ParameterError,
    PhysicalModelError,
    RobotNotFoundError,
    UnsupportedModelError,
    URDFError,
)

#: Built-in robots: name -> (URDF file name, gravity [m/s^2] along -z).
BUILTIN_ROBOTS: dict[str, tuple[str, float]] = {
    # The paper uses g = 9.8 m/s^2, not Pinocchio's default 9.81.
    "two_link": ("two_link.urdf", 9.8),
}

#: Joints locked by default when an example-robot-data model is loaded with ``lock=None``:
#: name -> (glob patterns, why). Pass ``lock=[]`` to lock nothing, or your own list.
DEFAULT_LOCKS: dict[str, tuple[tuple[str, ...], str]] = {
    "panda": (("panda_finger_joint*",), "gripper fingers (finger 2 mimics finger 1)"),
    "panda_collision": (("panda_finger_joint*",), "gripper fingers (finger 2 mimics finger 1)"),
    "baxter": (("?_gripper_?_finger_joint",), "gripper fingers (the right finger mimics the left)"),
    "bravo7_gripper": (("bravo_finger*_joint",), "gripper fingers, which carry no inertia (singular mass matrix)"),
    "alex_psyonic_hands": (("Left_*_q[12]", "Right_*_q[12]"), "hand fingers (the q2 joints mimic q1)"),
    "tiago": (("wheel_*", "hand_*"), "base wheels (passive in a fixed-base simulation) and hand fingers"),
    "tiago_no_hand": (("wheel_*",), "base wheels (passive in a fixed-base simulation)"),
    "tiago_dual": (
        ("wheel_*", "caster_*", "suspension_*", "hand_*"),
        "base wheels, casters and suspension (passive in a fixed-base simulation) and hand fingers",
    ),
    "tiago_pro": (
        ("wheel_*", "gripper_*"),
        "base wheels (passive in a fixed-base simulation) and gripper fingers (mimic joints)",
    ),
}


def robots_dir() -> Path:
    """Directory holding the built-in URDFs (inside the installed package, or the source tree)."""
    packaged = resources.files("fnftsm") / "_robots"
    if packaged.is_dir():
        return Path(str(packaged))
    source_tree = Path(__file__).resolve().parents[2] / "robots"
    if source_tree.is_dir():
        return source_tree
    raise FileNotFoundError(  # pragma: no cover - a broken installation
        "fnftsm's built-in robots are missing: neither fnftsm/_robots (installed) nor robots/ (source tree) exists; "
        "reinstall fnftsm"
    )


def example_robot_names() -> list[str]:
    """Names example-robot-data can load (floating-base ones are refused by :func:`load_robot`)."""
    try:
        import example_robot_data as erd
    except ImportError:  # pragma: no cover - declared dependency
        return []
    return sorted(erd.robots_loader.ROBOTS)


def available_robots() -> list[str]:
    """All robot names :func:`load_robot` accepts besides file paths (fixed-base models; see :func:`robot_catalog`)."""
    return [name for name, kind in robot_catalog().items() if kind == "fixed"]


@contextlib.contextmanager
def _capture_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom reports its errors there)."""
    out: list[str] = []
    try:
        fd = os.dup(2)
    except OSError:  # pragma: no cover - no stderr at all
        yield out
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(fd, 2)
            os.close(fd)
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))


def _parse_urdf(path: Path) -> tuple[Any, URDFScan]:
    if not path.exists():
        raise URDFError(str(path), "the file does not exist; check the path")
    if path.is_dir():
        raise URDFError(str(path), "this is a directory, not a URDF file")
    scan = scan_urdf(path)
    with _capture_stderr() as err:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    complaint = _urdfdom_errors(err)
    if failure is not None:
        if scan.looks_like_sdf and "robot" in (complaint + str(failure)).lower():
            complaint = f"this looks like an SDF model (<sdf>); fnftsm reads URDF files only. urdfdom: {complaint}"
        elif "XML_ERROR" in complaint:
            complaint = f"malformed XML: {complaint}"
        raise URDFError(str(path), complaint or str(failure)) from failure
    if complaint:
        # urdfdom reports some errors (a NaN mass, an unparsable inertia) and returns a model anyway,
        # with the offending values replaced by zeros: refuse rather than simulate a silently different robot
        raise URDFError(str(path), f"urdfdom reported errors and would substitute defaults: {complaint}")
    if scan.has_mimic:
        scan.mimic = mimic_relations(path)
    return model, scan


def _urdfdom_errors(err: list[str]) -> str:
    """The error lines urdfdom printed (each "Error: ..." is followed by "at line N in file.cpp")."""
    lines = [line.strip() for line in "".join(err).splitlines() if line.strip()]
    keep = [line for line in lines if not (line.startswith("at line ") and ".cpp" in line)]
    return " ".join(keep) if any(line.startswith("Error") for line in lines) else ""


def _geometries(model: Any, path: Path, package_dirs: Sequence[str], load: bool) -> tuple[Any, Any]:
    """The visual and collision geometry of a URDF model; None for each one not ``load``-ed or not loadable."""
    if not load:
        return None, None
    out = []
    for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
        try:
            with _capture_stderr():
                out.append(pin.buildGeomFromUrdf(model, str(path), kind, package_dirs=list(package_dirs)))
        except (ValueError, RuntimeError, OSError):
            # Missing meshes: the dynamics do not need them; replays fall back with a warning.
            out.append(None)
    return out[0], out[1]


def _example_loader(name: str) -> Any:
    import example_robot_data as erd

    return erd.robots_loader.ROBOTS[name]


@functools.lru_cache(maxsize=32)
def _load_example_robot(name: str) -> tuple[Any, str, URDFScan, list[str]]:
    """The model of an example-robot-data robot, built as its loader does, without loading meshes.

    example-robot-data's own ``load`` also builds the visual and collision geometry (seconds for the
    large models); the dynamics need only the URDF and the SRDF (reference postures, rotor parameters).
    Returns (model, URDF path, scan, package directories for the meshes).
    """
    from os.path import join

    from example_robot_data.utils import getModelPath

    loader = _example_loader(name)
    if not getattr(loader, "urdf_filename", ""):
        raise UnsupportedModelError(
            f"example-robot-data robot {name!r} is an SDF model ({getattr(loader, 'sdf_filename', '')}); fnftsm "
            f"loads URDF models of fixed-base arms only. Pick a fixed-base robot (`python -m fnftsm robots` lists "
            "them), such as 'ur5', 'panda' or 'kinova'"
        )
    sub = join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    try:
        model_path = loader.model_path or getModelPath(sub)
    except OSError as exc:
        raise UnsupportedModelError(
            f"example-robot-data robot {name!r}: its URDF {sub} is not installed ({exc}); reinstall example-robot-data"
        ) from exc
    path = join(model_path, sub)
    model, scan = _parse_urdf(Path(path))
    if getattr(loader, "srdf_filename", ""):
        srdf = join(model_path, loader.path, loader.srdf_subpath, loader.srdf_filename)
        with _capture_stderr():
            if getattr(loader, "has_rotor_parameters", False):
                pin.loadRotorParameters(model, srdf, False)
                model.armature = np.multiply(model.rotorInertia.flat, np.square(model.rotorGearRatio.flat))
            pin.loadReferenceConfigurations(model, srdf, False)
    return model, path, scan, [join(model_path, "../..")]


def robot_catalog() -> dict[str, str]:
    """Every robot name with its kind: ``"fixed"`` (loads), ``"floating"`` or ``"sdf"`` (refused by :func:`load_robot`).

    Read from example-robot-data's loader table (no model is loaded).
    """
    out = dict.fromkeys(BUILTIN_ROBOTS, "fixed")
    try:
        import example_robot_data as erd
    except ImportError:  # pragma: no cover - declared dependency
        return out
    for name, loader in sorted(erd.robots_loader.ROBOTS.items()):
        if not getattr(loader, "urdf_filename", ""):
            out[name] = "sdf"
        else:
            out[name] = "floating" if getattr(loader, "free_flyer", False) else "fixed"
    return out


def load_robot(
    spec: str | os.PathLike[str],
    *,
    lock: Mapping[str, float] | Sequence[str] | None = None,
    gravity: float | ArrayLike | None = None,
    package_dirs: Sequence[str] = (),
    geometry: bool = True,
) -> RobotModel:
    """Load a fixed-base robot arm.

    Args:
        spec: a built-in name (``"two_link"``, the paper's arm), an example-robot-data name
            (``"ur5"``, ``"panda"``, ``"kinova"``, ...) or a path to a URDF file.
        lock: joints to lock, either a mapping joint name -> joint coordinate [rad or m], or a
            list of names locked at the model's reference posture (example-robot-data's
            reference posture, else zero). Names may be glob patterns (``"panda_finger_*"``;
            ``*``, ``?``, ``[...]``). None (default) applies the model's default set,
            :data:`DEFAULT_LOCKS` (e.g. the Panda's fingers; nothing for URDF files); ``[]``
            locks nothing. Locking uses ``pin.buildReducedModel``. A locked mimic follower
            whose leader is locked too, by name, is locked at ``multiplier * leader + offset``.
        gravity: gravity magnitude along -z [m/s^2] or a full vector (3,). Default: 9.8 for the
            built-in paper arm (the paper's value), Pinocchio's 9.81 otherwise.
        package_dirs: directories where ``package://`` mesh URIs of a URDF file are resolved.
        geometry: also load visual and collision geometry (needed by replays only).

    Returns:
        A :class:`RobotModel`.

    Raises:
        RobotNotFoundError: unknown name (the message lists the valid ones).
        URDFError: missing or malformed URDF (the message names the path and the parser's complaint).
        UnsupportedModelError: floating base, SDF model, unsupported joint type, no actuated joint,
            or a free mimic joint (:class:`~fnftsm.errors.MimicJointError`).
        PhysicalModelError: physically invalid masses, inertias, axes, friction or gravity, or a mass
            matrix singular at the neutral configuration (see :mod:`fnftsm.dynamics.validity`).
        ModelTooLargeError: Pinocchio cannot allocate the model's data.
    """
    if not isinstance(spec, (str, os.PathLike)):
        raise ParameterError(
            f"robot spec = {spec!r} must be a robot name or a URDF path (str or os.PathLike); names are listed by "
            "fnftsm.dynamics.available_robots() and `python -m fnftsm robots`"
        )
    text = os.fspath(spec)
    if not text.strip():
        raise ParameterError("robot spec is an empty string; give a robot name (e.g. 'ur5') or a URDF path")
    ref_q: Any = None
    default_g = 9.81
    scan: URDFScan | None
    if text in BUILTIN_ROBOTS:
        fname, default_g = BUILTIN_ROBOTS[text]
        path = robots_dir() / fname
        model, scan = _parse_urdf(path)
        visual, collision = _geometries(model, path, package_dirs, geometry)
        name, source = text, text
    elif text in example_robot_names():
        if robot_catalog().get(text) == "floating":
            raise UnsupportedModelError(
                f"example-robot-data robot {text!r} has a floating base (a free-flyer root joint); fnftsm controls "
                "fixed-base arms. Pick a fixed-base robot (`python -m fnftsm robots` lists them, one per line, "
                "before the refused ones), such as 'ur5', 'panda' or 'kinova'"
            )
        model0, erd_path, scan, erd_dirs = _load_example_robot(text)
        check_model_structure(model0, f"example-robot-data robot {text!r}")
        model = pin.Model(model0)
        visual, collision = _geometries(model, Path(erd_path), [*package_dirs, *erd_dirs], geometry)
        refs = {str(e.key()): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}
        posture = getattr(_example_loader(text), "ref_posture", None)
        ref_q = refs.get(str(posture), refs.get("default", refs.get("standing")))
        name, source = text, text
    else:
        path = Path(text)
        if not path.exists() and path.suffix.lower() not in {".urdf", ".xml"}:
            raise RobotNotFoundError(text, available_robots())
        model, scan = _parse_urdf(path)
        visual, collision = _geometries(model, path, package_dirs, geometry)
        name, source = model.name or path.stem, str(path.resolve())

    g = default_g if gravity is None else gravity
    try:
        g_arr = np.asarray(g, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"gravity = {g!r} must be a number [m/s^2] or a vector of three") from exc
    g_vec = np.array([0.0, 0.0, -float(g_arr)]) if g_arr.ndim == 0 else as_vector("gravity", g_arr, 3)
    if not np.all(np.isfinite(g_vec)):
        raise PhysicalModelError(source, f"gravity = {g!r} m/s^2 is not finite", "pass a finite gravity")

    if lock is None:
        lock = list(DEFAULT_LOCKS.get(text, ((), ""))[0]) if text not in BUILTIN_ROBOTS else []
    locked: dict[str, float] = {}
    if isinstance(lock, str):
        raise ParameterError(f"lock={lock!r} must be a list of joint names or a mapping name -> value, not a string")
    if len(lock):
        model, visual, collision, locked = _lock(model, visual, collision, lock, ref_q, source, scan)
    check_model_structure(model, source)
    check_mimic(scan, [str(n) for n in list(model.names)[1:]], source)
    model.gravity.linear = g_vec
    spec_record: dict[str, Any] = {"robot": source, "lock": locked, "gravity": g_vec.tolist()}
    return RobotModel(model, name=name, source=source, visual_model=visual, collision_model=collision, spec=spec_record)


def match_joints(model: Any, patterns: Sequence[str], source: str) -> list[str]:
    """Joint names of ``model`` matched by names or glob patterns, in model order (each pattern must match)."""
    valid = [str(n) for n in list(model.names)[1:]]
    out: list[str] = []
    for pat in patterns:
        if not isinstance(pat, str):
            raise ParameterError(f"lock entry {pat!r} of {source} must be a joint name or a glob pattern (a str)")
        hits = [pat] if pat in valid else fnmatch.filter(valid, pat)
        if not hits:
            raise ParameterError(
                f"cannot lock joint {pat!r} of {source}: no such joint (and no joint matches it as a glob pattern); "
                f"joints are {valid}"
            )
        out.extend(h for h in hits if h not in out)
    return sorted(out, key=valid.index)


def _lock(
    model: Any,
    visual: Any,
    collision: Any,
    lock: Mapping[str, float] | Sequence[str],
    ref_q: Any,
    source: str,
    scan: URDFScan | None = None,
) -> tuple[Any, Any, Any, dict[str, float]]:
    by_value = isinstance(lock, Mapping)
    values: dict[str, float] = {}
    if by_value:
        for k, v in lock.items():  # type: ignore[union-attr]
            try:
                values[str(k)] = float(v)
            except (TypeError, ValueError) as exc:
                raise ParameterError(f"lock value {k!r}: {v!r} of {source} must be a number [rad or m]") from exc
        check_lock_values(source, values)
        names = match_joints(model, list(values), source)
        # a pattern's value applies to every joint it matches; an exact name wins over a pattern
        per_name = {n: next(v for p, v in values.items() if p == n or fnmatch.fnmatchcase(n, p)) for n in names}
        per_name.update({k: v for k, v in values.items() if k in per_name})
    else:
        names = match_joints(model, list(lock), source)
        per_name = {}
    q_lock = np.array(ref_q if ref_q is not None else pin.neutral(model), dtype=float)
    ids: list[int] = []
    locked: dict[str, float] = {}
    coords = np.asarray(pin.difference(model, pin.neutral(model), q_lock), dtype=float)
    for jname in names:
        jid = int(model.getJointId(jname))
        joint = model.joints[jid]
        if joint.nv != 1:
            raise UnsupportedModelError(
                f"cannot lock joint {jname!r} of {source}: it has {joint.nv} degrees of freedom"
            )
        if jname in per_name:
            coords[joint.idx_v] = per_name[jname]
        ids.append(jid)
    if scan is not None and not by_value:
        # a locked follower whose leader is locked too sits where its mimic relation puts it
        for jname in names:
            mimic = scan.mimic_of(jname)
            if mimic is not None and mimic[0] in names:
                leader = model.joints[model.getJointId(mimic[0])]
                coords[model.joints[model.getJointId(jname)].idx_v] = mimic[1] * coords[leader.idx_v] + mimic[2]
    q_lock = np.asarray(pin.integrate(model, pin.neutral(model), coords), dtype=float)
    for jname in names:
        locked[jname] = float(coords[model.joints[model.getJointId(jname)].idx_v])
    geoms = [g for g in (visual, collision) if g is not None]
    if geoms:
        reduced, reduced_geoms = pin.buildReducedModel(model, geoms, ids, q_lock)
        it = iter(reduced_geoms)
        visual = next(it) if visual is not None else None
        collision = next(it) if collision is not None else None
    else:
        reduced = pin.buildReducedModel(model, ids, q_lock)
    return reduced, visual, collision, locked


def rebuild_robot(spec: Mapping[str, Any], *, geometry: bool = True) -> RobotModel:
    """Rebuild a robot from the ``spec`` record a :class:`RobotModel` carries (e.g. in saved results)."""
    # a recorded lock is exactly what was locked: {} or None (older records) means nothing, not the defaults
    lock = spec.get("lock") or {}
    gravity = spec.get("gravity")
    robot = load_robot(spec["robot"], lock=lock, gravity=gravity, geometry=geometry)
    perturbation = spec.get("perturbation")
    if perturbation:
        from fnftsm.dynamics.perturbation import perturb_from_record

        robot = perturb_from_record(robot, perturbation)
    return robot

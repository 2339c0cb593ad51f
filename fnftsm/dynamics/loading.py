"""Loading robots: the built-in paper arm, example-robot-data names and URDF files."""

from __future__ import annotations

import contextlib
import functools
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fnftsm._validation import as_vector
from fnftsm.dynamics.robot import RobotModel, check_model_structure
from fnftsm.errors import ParameterError, RobotNotFoundError, UnsupportedModelError, URDFError

#: Built-in robots: name -> (URDF file name, gravity [m/s^2] along -z).
BUILTIN_ROBOTS: dict[str, tuple[str, float]] = {
    # The paper uses g = 9.8 m/s^2, not Pinocchio's default 9.81.
    "two_link": ("two_link.urdf", 9.8),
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
    """All robot names :func:`load_robot` accepts besides file paths."""
    return sorted(BUILTIN_ROBOTS) + example_robot_names()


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


def _parse_urdf(path: Path) -> Any:
    if not path.exists():
        raise URDFError(str(path), "the file does not exist; check the path")
    if path.is_dir():
        raise URDFError(str(path), "this is a directory, not a URDF file")
    try:
        ET.parse(path)
    except ET.ParseError as exc:
        raise URDFError(str(path), f"malformed XML: {exc}") from exc
    with _capture_stderr() as err:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            failure: Exception | None = exc
        else:
            failure = None
    if failure is not None:
        complaint = " ".join(line.strip() for line in "".join(err).splitlines() if line.strip())
        raise URDFError(str(path), complaint or str(failure)) from failure
    return model


def _geometry(model: Any, path: Path, kind: Any, package_dirs: Sequence[str]) -> Any:
    try:
        with _capture_stderr():
            return pin.buildGeomFromUrdf(model, str(path), kind, package_dirs=list(package_dirs))
    except (ValueError, RuntimeError, OSError):
        # Missing meshes: the dynamics do not need them; replays fall back with a warning.
        return None


@functools.lru_cache(maxsize=32)
def _load_example_robot(name: str) -> tuple[Any, Any, Any, str]:
    import example_robot_data as erd

    with _capture_stderr():
        wrapper = erd.load(name)
    path = str(erd.robots_loader.ROBOTS[name]().df_path)
    return wrapper.model, wrapper.visual_model, wrapper.collision_model, path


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
            ``q0``, else zero). Locking uses ``pin.buildReducedModel``.
        gravity: gravity magnitude along -z [m/s^2] or a full vector (3,). Default: 9.8 for the
            built-in paper arm (the paper's value), Pinocchio's 9.81 otherwise.
        package_dirs: directories where ``package://`` mesh URIs of a URDF file are resolved.
        geometry: also load visual and collision geometry (needed by replays only).

    Returns:
        A :class:`RobotModel`.

    Raises:
        RobotNotFoundError: unknown name (the message lists the valid ones).
        URDFError: missing or malformed URDF (the message names the path and the parser's complaint).
        UnsupportedModelError: floating base, unsupported joint type, or no actuated joint.
    """
    text = os.fspath(spec)
    ref_q: Any = None
    default_g = 9.81
    if text in BUILTIN_ROBOTS:
        fname, default_g = BUILTIN_ROBOTS[text]
        path = robots_dir() / fname
        model = _parse_urdf(path)
        visual = _geometry(model, path, pin.GeometryType.VISUAL, package_dirs) if geometry else None
        collision = _geometry(model, path, pin.GeometryType.COLLISION, package_dirs) if geometry else None
        name, source = text, text
    elif text in example_robot_names():
        model0, visual0, collision0, _ = _load_example_robot(text)
        check_model_structure(model0, f"example-robot-data robot {text!r}")
        model = pin.Model(model0)
        visual = visual0.copy() if (geometry and visual0 is not None) else None
        collision = collision0.copy() if (geometry and collision0 is not None) else None
        refs = {str(e.key()): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}
        ref_q = refs.get("default", refs.get("standing"))
        name, source = text, text
    else:
        path = Path(text)
        if not path.exists() and path.suffix.lower() not in {".urdf", ".xml"}:
            raise RobotNotFoundError(text, available_robots())
        model = _parse_urdf(path)
        visual = _geometry(model, path, pin.GeometryType.VISUAL, package_dirs) if geometry else None
        collision = _geometry(model, path, pin.GeometryType.COLLISION, package_dirs) if geometry else None
        name, source = model.name or path.stem, str(path.resolve())

    g = default_g if gravity is None else gravity
    g_arr = np.asarray(g, dtype=float)
    g_vec = np.array([0.0, 0.0, -float(g_arr)]) if g_arr.ndim == 0 else as_vector("gravity", g_arr, 3)

    locked: dict[str, float] = {}
    if lock:
        model, visual, collision, locked = _lock(model, visual, collision, lock, ref_q, source)
    check_model_structure(model, source)
    model.gravity.linear = g_vec
    spec_record: dict[str, Any] = {"robot": source, "lock": locked or None, "gravity": g_vec.tolist()}
    return RobotModel(model, name=name, source=source, visual_model=visual, collision_model=collision, spec=spec_record)


def _lock(
    model: Any,
    visual: Any,
    collision: Any,
    lock: Mapping[str, float] | Sequence[str],
    ref_q: Any,
    source: str,
) -> tuple[Any, Any, Any, dict[str, float]]:
    names = list(lock.keys()) if isinstance(lock, Mapping) else list(lock)
    if isinstance(lock, str):
        raise ParameterError(f"lock={lock!r} must be a list of joint names or a mapping name -> value, not a string")
    q_lock = np.array(ref_q if ref_q is not None else pin.neutral(model), dtype=float)
    ids: list[int] = []
    locked: dict[str, float] = {}
    valid = [str(n) for n in list(model.names)[1:]]
    for jname in names:
        if not model.existJointName(jname):
            raise ParameterError(f"cannot lock joint {jname!r} of {source}: no such joint; joints are {valid}")
        jid = int(model.getJointId(jname))
        joint = model.joints[jid]
        if joint.nq != 1:
            raise UnsupportedModelError(
                f"cannot lock joint {jname!r} of {source}: only one-coordinate joints can be locked by value"
            )
        if isinstance(lock, Mapping):
            q_lock[joint.idx_q] = float(lock[jname])
        locked[jname] = float(q_lock[joint.idx_q])
        ids.append(jid)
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
    lock = spec.get("lock") or None
    gravity = spec.get("gravity")
    robot = load_robot(spec["robot"], lock=lock, gravity=gravity, geometry=geometry)
    perturbation = spec.get("perturbation")
    if perturbation:
        from fnftsm.dynamics.perturbation import perturb_from_record

        robot = perturb_from_record(robot, perturbation)
    return robot

"""Task-space metrics: the tool's position error in millimetres and orientation error in degrees.

They are computed from the *true* plant's joint trajectory (``Result.q``) through forward
kinematics, against the target path itself (not the IK's joint reference): the IK residual and the
joint tracking error both show up in them. The target is rebuilt from the result's metadata
(``metadata["reference"]``, the :class:`~fnftsm.task.reference.TaskReference` description), so a
saved run is measured without recomputing the IK.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm.dynamics import RobotModel
from fnftsm.errors import ParameterError
from fnftsm.result import Result
from fnftsm.task.paths import Path, path_from_dict

__all__ = ["task_errors", "task_path", "task_summary", "tool_trace"]

FloatArray = NDArray[np.float64]


def task_path(result: Result) -> tuple[Path, str, bool] | None:
    """The target path, the tool frame and whether orientation was tracked, from a result's metadata.

    Returns:
        None when the run did not follow a tool path.
    """
    if not result.follows_tool_path:
        return None
    ref = result.metadata["reference"]
    return path_from_dict(ref["path"]), str(ref["frame"]), bool(ref.get("orientation_tracked", True))


def tool_trace(result: Result, robot: RobotModel, frame: str) -> tuple[FloatArray, FloatArray]:
    """World positions [m] (N, 3) and rotations (N, 3, 3) of ``frame`` along the run (forward kinematics)."""
    if robot.nq != result.nq:
        raise ParameterError(
            f"robot {robot.name!r} has nq = {robot.nq} but the result has nq = {result.nq}; pass the run's robot"
        )
    return robot.frame_placements(result.q, frame)


def _angles(r_target: FloatArray, r: FloatArray) -> FloatArray:
    m = np.einsum("nji,njk->nik", r_target, r)  # R_target^T R
    s = 0.5 * np.sqrt((m[:, 2, 1] - m[:, 1, 2]) ** 2 + (m[:, 0, 2] - m[:, 2, 0]) ** 2 + (m[:, 1, 0] - m[:, 0, 1]) ** 2)
    c = 0.5 * (m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2] - 1.0)
    return np.arctan2(s, c)


def task_errors(result: Result, robot: RobotModel) -> tuple[FloatArray, FloatArray]:
    """Tool position error [m] and orientation error [rad] at each sample, shape (N,) each.

    Args:
        result: a run that followed a tool path (its metadata holds the ``TaskReference``).
        robot: the true plant (or any model with the same kinematics).

    Raises:
        ParameterError: the run did not follow a tool path.
    """
    path, frame, _ = _followed_path(result)
    return _errors(result, robot, path, frame)


def _followed_path(result: Result) -> tuple[Path, str, bool]:
    found = task_path(result)
    if found is None:
        raise ParameterError("this run followed a joint reference, not a tool path; task metrics need --path")
    return found


def _errors(result: Result, robot: RobotModel, path: Path, frame: str) -> tuple[FloatArray, FloatArray]:
    pos, rot = tool_trace(result, robot, frame)
    return np.linalg.norm(pos - path.positions(result.t), axis=1), _angles(path.rotations(result.t), rot)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def task_summary(result: Result, robot: RobotModel, t0: float = 2.0) -> dict[str, Any]:
    """Task metrics of a run as a JSON-friendly dict (scalars), beside :func:`fnftsm.metrics.summary`.

    Keys (``<t0>`` formatted with ``{:g}``):

    * ``task_frame``: the tool frame;
    * ``task_rmse_after_<t0>s_mm``, ``task_max_after_<t0>s_mm``: tool position error after t0 [mm];
    * ``task_max_mm``: the largest position error over the whole run [mm];
    * ``task_orientation_rmse_after_<t0>s_deg``, ``task_orientation_max_after_<t0>s_deg``: orientation
      error after t0 [deg] (None when the IK tracked position only);
    * ``ik_residual_max_mm``, ``ik_residual_max_deg``: the IK's own residual (what the joint reference misses).

    Raises:
        ParameterError: the run did not follow a tool path, or ``t0`` is outside it.
    """
    path, frame, orient = _followed_path(result)
    if not (math.isfinite(t0) and result.t[0] <= t0 <= result.t[-1]):
        raise ParameterError(f"t0 = {t0!r} s must lie within the run [{result.t[0]:g}, {result.t[-1]:g}] s")
    err_p, err_o = _errors(result, robot, path, frame)  # the path rebuilt once
    window = result.t >= t0
    tag = f"{float(t0):g}"
    ik = result.metadata["reference"].get("ik_residual", {})
    out: dict[str, Any] = {
        "task_frame": frame,
        f"task_rmse_after_{tag}s_mm": _finite(float(np.sqrt(np.mean(err_p[window] ** 2))) * 1e3),
        f"task_max_after_{tag}s_mm": _finite(float(np.max(err_p[window])) * 1e3),
        "task_max_mm": _finite(float(np.max(err_p)) * 1e3),
        f"task_orientation_rmse_after_{tag}s_deg": None,
        f"task_orientation_max_after_{tag}s_deg": None,
        "ik_residual_max_mm": ik.get("max_position_mm"),
        "ik_residual_max_deg": ik.get("max_orientation_deg"),
    }
    if orient:
        deg = np.degrees(err_o[window])
        out[f"task_orientation_rmse_after_{tag}s_deg"] = _finite(float(np.sqrt(np.mean(deg**2))))
        out[f"task_orientation_max_after_{tag}s_deg"] = _finite(float(np.max(deg)))
    return out

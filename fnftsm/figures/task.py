"""Figures of tool-path runs (:mod:`fnftsm.task`): tool error over time, the path from above.

Drawn as :mod:`fnftsm.figures.runs` (each returns a Chart or None); the tool's trace is the forward
kinematics of the run's q on the robot rebuilt from the result's ``robot_spec``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fnftsm.figures.analysis import minmax_decimate
from fnftsm.figures.base import MAX_POINTS, REFERENCE, Chart, Series, figure, legend, xlabel
from fnftsm.result import Result

__all__ = ["task_error", "task_top_view"]


def _traces(series: Sequence[Series]) -> list[tuple[Series, np.ndarray, np.ndarray, np.ndarray]]:
    """For each tool-path run: (series, target positions, tool positions, position error [mm])."""
    from fnftsm.dynamics import rebuild_robot
    from fnftsm.task.metrics import task_path, tool_trace

    out = []
    cache: dict[str, object] = {}
    for s in series:
        r: Result = s.result
        found = task_path(r)
        spec = r.metadata.get("robot_spec")
        if found is None or not isinstance(spec, dict):
            continue
        key = repr(sorted(spec.items()))
        robot = cache.get(key) or rebuild_robot(spec, geometry=False)
        cache[key] = robot
        path, frame, _ = found
        tool, _ = tool_trace(r, robot, frame)  # type: ignore[arg-type]
        target = path.positions(r.t)
        out.append((s, target, tool, np.linalg.norm(tool - target, axis=1) * 1e3))
    return out


def task_error(series: Sequence[Series]) -> Chart | None:
    """Tool position error [mm] over time (log scale), or None when no run follows a tool path."""
    rows = _traces(series)
    if not rows:
        return None
    with figure(1, 1, 3.2) as (fig, axes):
        ax = axes.flat[0]
        for s, _, _, err in rows:
            ax.plot(*minmax_decimate(s.result.t, np.maximum(err, 1e-6), MAX_POINTS), color=s.color, label=s.label)
        ax.set_yscale("log")
        ax.set_ylabel("|p_target - p_tool| [mm]")
        xlabel(ax, "time [s]")
        legend(fig, axes)
        return Chart(
            fig,
            "Tool position error",
            "Distance between the tool (forward kinematics of the true plant's q) and the target path [mm].",
        )


def task_top_view(series: Sequence[Series]) -> Chart | None:
    """The target path and each run's tool trace seen from above (x-y plane), or None without a tool path."""
    rows = _traces(series)
    if not rows:
        return None
    with figure(1, 1, 5.0) as (fig, axes):
        ax = axes.flat[0]
        target = rows[0][1]
        ax.plot(target[:, 0], target[:, 1], label="target path", **REFERENCE)
        for s, _, tool, _ in rows:
            step = max(1, tool.shape[0] // MAX_POINTS)
            ax.plot(tool[::step, 0], tool[::step, 1], color=s.color, label=s.label, linewidth=1.0)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        legend(fig, axes)
        return Chart(fig, "Tool path from above", "Target path (dashed) and the tool's trace, world x-y plane.")

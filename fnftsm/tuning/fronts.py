"""Held-out Pareto fronts of tracking against effort, and their hypervolume.

Each point is one parameter set's held-out medians: tracking (the objective, e.g. RMSE) and the budget's
effort metric, both minimised. A method's front is the non-dominated subset of its points (default
gains and the tuned gains at every budget). Its hypervolume is the area it dominates inside the box
bounded by the robot's reference point, measured on the axes of the fronts figure: ``log10`` of the tracking
value, and ``log10`` of chattering, effort and peak torque (saturation, which may be 0, stays linear), so
a front that is ten times better on one axis over its whole width gains one decade times that width.

The reference point is one per robot and is stored in ``compare.json``: the largest value of each axis
among all the robot's points (every method, default and tuned), pushed out by :data:`REFERENCE_MARGIN`
(in transformed units) so that the worst points still count.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fnftsm.errors import ParameterError

__all__ = ["REFERENCE_MARGIN", "hypervolume", "pareto_front", "reference_point", "transform"]

#: How far beyond the worst point the reference point lies, in transformed units (a tenth of a decade).
REFERENCE_MARGIN = 0.1


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the non-dominated points (both coordinates minimised), sorted by the first coordinate.

    A point is dominated when another is at most as large on both axes and smaller on one; of equal
    points the first is kept. Points with a non-finite coordinate are never on the front.
    """
    idx = [i for i, (x, y) in enumerate(points) if math.isfinite(x) and math.isfinite(y)]
    idx.sort(key=lambda i: (points[i][0], points[i][1], i))
    front: list[int] = []
    best_y = math.inf
    for i in idx:
        y = points[i][1]
        if y < best_y:
            front.append(i)
            best_y = y
    return front


def transform(values: Sequence[float], log: bool) -> np.ndarray:
    """The axis values the hypervolume is measured in: ``log10`` on a log axis (values must be > 0)."""
    x = np.asarray(values, dtype=float)
    if not log:
        return x
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > 0, np.log10(np.where(x > 0, x, 1.0)), -np.inf)


def reference_point(points: Sequence[tuple[float, float]], log: tuple[bool, bool]) -> tuple[float, float]:
    """The reference point of a set of points, in their own units: the worst of each axis, pushed out."""
    finite = [(x, y) for x, y in points if math.isfinite(x) and math.isfinite(y)]
    if not finite:
        raise ParameterError("a reference point needs at least one finite point")
    ref = []
    for axis in range(2):
        worst = max(p[axis] for p in finite)
        if log[axis] and worst > 0:
            ref.append(float(10.0 ** (math.log10(worst) + REFERENCE_MARGIN)))
        else:
            ref.append(float(worst + max(REFERENCE_MARGIN * abs(worst), REFERENCE_MARGIN)))
    return ref[0], ref[1]


def hypervolume(points: Sequence[tuple[float, float]], reference: tuple[float, float], log: tuple[bool, bool]) -> float:
    """Area dominated by ``points`` inside the box below ``reference``, on the transformed axes.

    Points beyond the reference on either axis contribute nothing. Exact for two objectives: the
    front is swept by the first coordinate: each front point adds ``(x_next - x) * (ref_y - y)``, with
    ``x_next`` the next front point's first coordinate (the reference's after the last).
    """
    if not points:
        return 0.0
    xs = transform([p[0] for p in points], log[0])
    ys = transform([p[1] for p in points], log[1])
    rx = float(transform([reference[0]], log[0])[0])
    ry = float(transform([reference[1]], log[1])[0])
    inside = [(float(x), float(y)) for x, y in zip(xs, ys, strict=True) if x < rx and y < ry]
    if not inside:
        return 0.0
    lows = [(x if math.isfinite(x) else None, y if math.isfinite(y) else None) for x, y in inside]
    if any(a is None or b is None for a, b in lows):
        raise ParameterError("hypervolume on a log axis needs values > 0 (a zero effort has no log)")
    front = [inside[i] for i in pareto_front(inside)]
    area = 0.0
    for k, (x, y) in enumerate(front):
        x_next = front[k + 1][0] if k + 1 < len(front) else rx
        area += (x_next - x) * (ry - y)
    return float(area)

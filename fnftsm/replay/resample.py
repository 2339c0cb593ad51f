"""Uniform time grids and resampling of configurations onto them.

A replay shows frames on a uniform grid ``t0 + k / fps``, k = 0, 1, ..., whatever the time steps
of the simulation were. Configurations between two samples are interpolated on the configuration
manifold (:meth:`fnftsm.RobotModel.interpolate`), so continuous joints stored as (cos, sin) stay
on the unit circle; Euclidean models use the same linear interpolation, vectorized.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fnftsm.dynamics import RobotModel
from fnftsm.errors import ParameterError

__all__ = ["frame_count", "frame_times", "resample_configurations"]

FloatArray = NDArray[np.float64]

# Relative slack on duration * fps so that, e.g., 10 s at 30 fps gives 301 frames despite rounding.
_GRID_SLACK = 1e-9


def frame_count(duration: float, fps: float) -> int:
    """Number of frames of a uniform grid covering ``[0, duration]`` at ``fps``: ``floor(duration·fps) + 1``.

    Args:
        duration: time span [s], >= 0.
        fps: frame rate [1/s], > 0.
    """
    if not (math.isfinite(duration) and duration >= 0):
        raise ParameterError(f"duration = {duration!r} s must be finite and >= 0")
    if not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps = {fps!r} must be a finite number > 0 (frames per second)")
    return math.floor(duration * fps * (1 + _GRID_SLACK) + _GRID_SLACK) + 1


def frame_times(t0: float, t1: float, fps: float) -> FloatArray:
    """Frame times ``t0 + k / fps`` for k = 0 .. frame_count(t1 - t0, fps) - 1 [s].

    The last frame is at or before ``t1`` (it equals ``t1`` when ``(t1 - t0)·fps`` is an integer).
    Frame indices are strictly increasing integers, so no two keyframes share a frame.
    """
    n = frame_count(t1 - t0, fps)
    return t0 + np.arange(n, dtype=np.float64) / fps


def resample_configurations(robot: RobotModel, t: FloatArray, q: FloatArray, times: FloatArray) -> FloatArray:
    """Configurations at ``times``, interpolated between the samples ``(t, q)``.

    Times outside ``[t[0], t[-1]]`` hold the first or last configuration (a shorter run waits at
    its end while a longer one in the same replay finishes).

    Args:
        robot: the robot (its ``interpolate`` is used when nq != nv).
        t: sample times [s], shape (N,), strictly increasing.
        q: configurations, shape (N, nq).
        times: query times [s], shape (M,).

    Returns:
        Configurations, shape (M, nq).
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    times = np.clip(np.asarray(times, dtype=np.float64), t[0], t[-1])
    if t.size == 1:
        return np.repeat(q[:1], times.size, axis=0)
    k = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
    u = np.clip((times - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)
    if robot.is_euclidean:
        return q[k] + u[:, None] * (q[k + 1] - q[k])
    return np.array([robot.interpolate(q[i], q[i + 1], float(s)) for i, s in zip(k, u, strict=True)])

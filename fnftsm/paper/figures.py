"""The paper's Figures 2-5 from results, drawn by the figure layer (:mod:`fnftsm.figures.runs`).

By content: tracking (Fig. 2), position error (Fig. 3), control input of method 1 (Fig. 4) and
disturbance estimation (Fig. 5). Each function takes results (saved or fresh), returns the
matplotlib figure and optionally saves it (the format from the file's suffix); nothing here
simulates. matplotlib is imported when a function here is called.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_path
from fnftsm.errors import ParameterError
from fnftsm.figures import runs
from fnftsm.figures.base import DEFAULT_COLORS, Chart, Series
from fnftsm.result import Result

__all__ = ["close", "plot_control", "plot_disturbance", "plot_error", "plot_tracking"]


def _series(results: Mapping[str, Result] | Result, what: str) -> list[Series]:
    """One Result (labelled by its controller) or a mapping label -> Result, as coloured series."""
    if isinstance(results, Result):
        results = {str(results.metadata.get("controller", "run")): results}
    if not isinstance(results, Mapping) or not results:
        raise ParameterError(
            f"{what} takes a Result or a non-empty dict label -> Result, got {type(results).__name__}; "
            'e.g. {"method 1": result}'
        )
    for label, r in results.items():
        if not isinstance(r, Result):
            raise ParameterError(f"{what}: results[{label!r}] is a {type(r).__name__}, not a Result")
    return [Series(label, DEFAULT_COLORS[k % len(DEFAULT_COLORS)], r) for k, (label, r) in enumerate(results.items())]


def _one(result: Result, what: str) -> list[Series]:
    if not isinstance(result, Result):
        raise ParameterError(f"{what} takes one Result, got {type(result).__name__}; pass e.g. results['method 1']")
    label = result.metadata.get("label", result.metadata.get("controller", "run"))
    return [Series(str(label), DEFAULT_COLORS[0], result)]


def _finish(chart: Chart, path: str | Path | None) -> Any:
    fig = chart.figure
    if path is not None:
        target = Path(path)
        fmt = target.suffix.lstrip(".") or None  # the temporary's name ends in .part: say the format
        with atomic_path(target) as tmp:
            fig.savefig(tmp, dpi=120, format=fmt)
    return fig


def plot_tracking(
    results: Mapping[str, Result] | Result, path: str | Path | None = None, zoom: tuple[float, float] | None = None
) -> Any:
    """Joint positions of each result against the reference (paper Fig. 2), one panel per joint."""
    chart = runs.tracking(_series(results, "plot_tracking"))
    if chart is None:
        raise ParameterError(
            "plot_tracking plots joint positions, which are (cos, sin) pairs for continuous joints; "
            "use plot_error for robots with continuous joints"
        )
    if zoom is not None:
        for ax in chart.figure.axes:
            ax.set_xlim(*zoom)
    return _finish(chart, path)


def plot_error(results: Mapping[str, Result] | Result, path: str | Path | None = None, tol: float = 0.01) -> Any:
    """Tracking error magnitude |e| = |q_ref - q| (paper Fig. 3) on a log scale, with the tol line."""
    return _finish(runs.error(_series(results, "plot_error"), tol), path)


def plot_control(result: Result, path: str | Path | None = None) -> Any:
    """Applied (and, where saturated, commanded) torque of one result (paper Fig. 4)."""
    return _finish(runs.torque(_one(result, "plot_control")), path)


def plot_disturbance(result: Result, path: str | Path | None = None) -> Any:
    """True disturbance, the observer's estimate and the estimation error of one result (paper Fig. 5)."""
    series = _one(result, "plot_disturbance")
    chart = runs.observer(series)
    if chart is None:
        raise ParameterError(
            f"plot_disturbance: {series[0].label} has no disturbance estimate (tau_hat is zero throughout); "
            "pass a run of a controller with an observer"
        )
    return _finish(chart, path)


def close(fig: Any) -> None:
    """Free a figure's drawing (the figures here are not held by pyplot)."""
    fig.clear()

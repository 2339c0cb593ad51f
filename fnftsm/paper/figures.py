"""Figures from results (matplotlib, imported only when a function here is called).

The paper's Figures 2-5 by content: tracking (Fig. 2), position error (Fig. 3), control input
of method 1 (Fig. 4) and disturbance estimation (Fig. 5). Each function takes results (saved
or fresh), returns the matplotlib Figure and optionally saves it; nothing here simulates.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm._io import atomic_path
from fnftsm.errors import ParameterError, require
from fnftsm.result import Result

__all__ = ["close", "plot_control", "plot_disturbance", "plot_error", "plot_tracking"]

_STYLE = {"reference": {"color": "k", "linestyle": "--", "linewidth": 1.2}}
_COLORS = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown"]


def _plt() -> Any:
    matplotlib = require("matplotlib", "plot", "plotting")
    matplotlib.use("Agg", force=False)
    return require("matplotlib.pyplot", "plot", "plotting")


def _finish(fig: Any, path: str | Path | None) -> Any:
    fig.tight_layout()
    if path is not None:
        target = Path(path)
        fmt = target.suffix.lstrip(".") or None  # the temporary's name ends in .part: say the format
        with atomic_path(target) as tmp:
            fig.savefig(tmp, dpi=120, format=fmt)
    return fig


def _named(results: Mapping[str, Result] | Result, what: str) -> Mapping[str, Result]:
    """Accept one Result (labelled by its controller) or a mapping label -> Result."""
    if isinstance(results, Result):
        return {str(results.metadata.get("controller", "run")): results}
    if not isinstance(results, Mapping) or not results:
        raise ParameterError(
            f"{what} takes a Result or a non-empty dict label -> Result, got {type(results).__name__}; "
            'e.g. {"method 1": result}'
        )
    for label, r in results.items():
        if not isinstance(r, Result):
            raise ParameterError(f"{what}: results[{label!r}] is a {type(r).__name__}, not a Result")
    return results


def _one(result: Result, what: str) -> Result:
    if not isinstance(result, Result):
        raise ParameterError(f"{what} takes one Result, got {type(result).__name__}; pass e.g. results['method 1']")
    return result


def plot_tracking(
    results: Mapping[str, Result] | Result, path: str | Path | None = None, zoom: tuple[float, float] | None = None
) -> Any:
    """Joint positions of each result against the reference (paper Fig. 2), one panel per joint."""
    results = _named(results, "plot_tracking")
    plt = _plt()
    first = next(iter(results.values()))
    nv = first.nv
    if first.nq != nv:
        raise ParameterError(
            "plot_tracking plots joint positions, which are (cos, sin) pairs for continuous joints; "
            "use plot_error for robots with continuous joints"
        )
    fig, axes = plt.subplots(nv, 1, figsize=(8, 2.6 * nv), sharex=True, squeeze=False)
    for j in range(nv):
        ax = axes[j, 0]
        ax.plot(first.t, first.q_ref[:, j], label="reference", **_STYLE["reference"])
        for (label, r), col in zip(results.items(), _COLORS, strict=False):
            ax.plot(r.t, r.q[:, j], color=col, label=label, linewidth=1.0)
        ax.set_ylabel(f"q{j + 1} [rad]")
        ax.grid(True, alpha=0.3)
        if zoom is not None:
            ax.set_xlim(*zoom)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("Position tracking (paper Fig. 2)")
    axes[-1, 0].set_xlabel("time [s]")
    return _finish(fig, path)


def plot_error(results: Mapping[str, Result] | Result, path: str | Path | None = None, tol: float = 0.01) -> Any:
    """Tracking errors e = q_ref - q (paper Fig. 3) with the ±tol band, symmetric-log scale."""
    results = _named(results, "plot_error")
    plt = _plt()
    first = next(iter(results.values()))
    nv = first.nv
    fig, axes = plt.subplots(nv, 1, figsize=(8, 2.6 * nv), sharex=True, squeeze=False)
    for j in range(nv):
        ax = axes[j, 0]
        for (label, r), col in zip(results.items(), _COLORS, strict=False):
            ax.plot(r.t, r.e[:, j], color=col, label=label, linewidth=1.0)
        ax.axhspan(-tol, tol, color="0.85", zorder=0, label=f"|e| <= {tol:g} rad")
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.set_ylabel(f"e{j + 1} [rad]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("Position error (paper Fig. 3), symmetric log scale below 1e-4 rad")
    axes[-1, 0].set_xlabel("time [s]")
    return _finish(fig, path)


def plot_control(result: Result, path: str | Path | None = None, clip_quantile: float = 0.995) -> Any:
    """Control input of one result (paper Fig. 4); the y range skips the initial kick, shown in an inset."""
    result = _one(result, "plot_control")
    plt = _plt()
    nv = result.nv
    fig, axes = plt.subplots(nv, 1, figsize=(8, 2.6 * nv), sharex=True, squeeze=False)
    for j in range(nv):
        ax = axes[j, 0]
        ax.plot(result.t, result.tau[:, j], color=_COLORS[j % len(_COLORS)], linewidth=1.0)
        body = (
            np.abs(result.tau[result.t > result.t[0] + 0.2, j]) if result.duration > 0.4 else np.abs(result.tau[:, j])
        )
        lim = float(np.quantile(body, clip_quantile)) * 1.2 if body.size else 1.0
        peak = float(np.max(np.abs(result.tau[:, j])))
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"tau{j + 1} [N m]")
        ax.grid(True, alpha=0.3)
        if peak > lim:
            ax.text(
                0.99,
                0.95,
                f"peak |tau| = {peak:.3g} N m at t = {result.t[np.argmax(np.abs(result.tau[:, j]))]:.3g} s (clipped)",
                transform=ax.transAxes,
                ha="right",
                va="top",
                fontsize=8,
            )
    label = result.metadata.get("label", result.metadata.get("controller", ""))
    axes[0, 0].set_title(f"Control input of {label} (paper Fig. 4)")
    axes[-1, 0].set_xlabel("time [s]")
    return _finish(fig, path)


def plot_disturbance(result: Result, path: str | Path | None = None) -> Any:
    """True disturbance and the observer's estimate (paper Fig. 5)."""
    result = _one(result, "plot_disturbance")
    plt = _plt()
    nv = result.nv
    fig, axes = plt.subplots(nv, 1, figsize=(8, 2.6 * nv), sharex=True, squeeze=False)
    for j in range(nv):
        ax = axes[j, 0]
        ax.plot(result.t, result.tau_dist[:, j], label="true disturbance tau_d", **_STYLE["reference"])
        ax.plot(result.t, result.tau_hat[:, j], color="tab:red", label="estimate tau_hat", linewidth=1.0)
        ax.set_ylabel(f"joint {j + 1} [N m]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    label = result.metadata.get("label", result.metadata.get("controller", ""))
    axes[0, 0].set_title(f"Disturbance estimation of {label} (paper Fig. 5)")
    axes[-1, 0].set_xlabel("time [s]")
    return _finish(fig, path)


def close(fig: Any) -> None:
    """Close a figure (free its memory)."""
    _plt().close(fig)

"""Figures of studies and tuning trials (drawn as :mod:`fnftsm.figures.runs`, returning a Chart).

The comparison's fronts are drawn with these helpers by :func:`fnftsm.tuning.comparison.fronts_chart`.
"""

from __future__ import annotations

import math

import numpy as np

from fnftsm.figures.analysis import Trials, pareto_mask, running_best
from fnftsm.figures.base import Chart, FloatArray, figure, hide_unused, legend, log_axis

__all__ = ["history", "importances", "study_distributions", "tradeoff", "trial_front"]

# ----------------------------------------------------------------------------- studies

#: Study metrics shown as distributions: (key template, axis label, log scale).
STUDY_METRICS: tuple[tuple[str, str, bool], ...] = (
    ("rmse_after_{t0}s_rad", "RMSE after {t0} s [rad]", True),
    ("chattering_Nm_per_s", "chattering [N m/s]", True),
    ("torque_rms_Nm", "RMS torque [N m]", False),
    ("first_reach_s", "first reach |e| ≤ tol [s]", False),
)


def study_distributions(values: dict[str, tuple[str, dict[str, FloatArray]]], t0: str) -> Chart | None:
    """Box plots with the individual runs, per metric and joint, one box per study.

    Args:
        values: per study label, ``(colour, {metric key: values (n_runs, nv)})``.
        t0: the metric window's start, as in the metric names [s].
    """
    metrics = [
        (m.format(t0=t0), lab.format(t0=t0), log)
        for m, lab, log in STUDY_METRICS
        if any(m.format(t0=t0) in v for _, v in values.values())
    ]
    if not metrics:
        return None
    rng = np.random.default_rng(0)  # jitter of the points only
    nrows, ncols = math.ceil(len(metrics) / 2), min(2, len(metrics))
    with figure(nrows, ncols, 1.0 + 2.6 * nrows) as (fig, axes):
        for k, (metric, label, log) in enumerate(metrics):
            ax = axes.flat[k]
            nv = max(v[metric].shape[1] for _, v in values.values() if metric in v)
            width = 0.8 / len(values)
            for i, (study, (color, vals)) in enumerate(values.items()):
                if metric not in vals:
                    continue
                x = vals[metric]
                for j in range(x.shape[1]):
                    col = x[:, j][np.isfinite(x[:, j])]
                    if log:
                        col = col[col > 0]
                    pos = j + (i - (len(values) - 1) / 2) * width
                    if col.size:
                        ax.boxplot(
                            [col],
                            positions=[pos],
                            widths=width * 0.8,
                            showfliers=False,
                            patch_artist=True,
                            boxprops={"facecolor": color + "40", "edgecolor": color},
                            medianprops={"color": color, "linewidth": 1.6},
                            whiskerprops={"color": color},
                            capprops={"color": color},
                        )
                        ax.plot(
                            pos + rng.uniform(-width / 4, width / 4, col.size),
                            col,
                            ".",
                            color=color,
                            ms=3,
                            alpha=0.6,
                            label=study,
                        )
            ax.set_xticks(range(nv), [f"joint {j + 1}" for j in range(nv)])
            ax.set_xlim(-0.6, nv - 0.4)
            ax.grid(True, axis="x", alpha=0)
            if log:
                log_axis(ax)
            ax.set_ylabel(label)
        hide_unused(axes, len(metrics))
        legend(fig, axes)
        return Chart(
            fig,
            "Distributions over the runs",
            "Each point is one run; boxes span the quartiles, whiskers 1.5 times the interquartile range, "
            "the thick line is the median. Diverged runs have no metrics and are listed in the table.",
        )


def tradeoff(points: dict[str, tuple[str, FloatArray, FloatArray]], title: str, caption: str) -> Chart | None:
    """Tracking against chattering, one colour per group, with the Pareto front of all points.

    Args:
        points: per label, ``(colour, chattering [N m/s], tracking RMSE [rad])``.
        title: figure title.
        caption: figure caption.
    """
    allx = np.concatenate([p[1] for p in points.values()]) if points else np.empty(0)
    ally = np.concatenate([p[2] for p in points.values()]) if points else np.empty(0)
    if not np.any(np.isfinite(allx) & np.isfinite(ally)):
        return None
    with figure(1, 1, 4.2) as (fig, axes):
        ax = axes.flat[0]
        for label, (color, x, y) in points.items():
            ax.plot(x, y, "o", color=color, ms=5, alpha=0.75, label=label)
        front = pareto_mask(allx, ally)
        order = np.argsort(allx[front])
        ax.step(
            allx[front][order],
            ally[front][order],
            where="post",
            color="#222222",
            lw=1.0,
            label="Pareto front (all runs)",
        )
        positive = (allx > 0) & (ally > 0)
        if np.any(positive):
            log_axis(ax, "x")
            log_axis(ax, "y")
        ax.set_xlabel("chattering, worst joint [N m/s]")
        ax.set_ylabel("tracking RMSE, worst joint [rad]")
        legend(fig, axes)
        return Chart(fig, title, caption)


# ----------------------------------------------------------------------------- tuning


def history(trials: Trials, minimize: bool = True) -> Chart | None:
    """Objective value of each trial, the best so far, and the failed or infeasible trials."""
    if trials.values.shape[1] == 0 or trials.number.size == 0:
        return None
    nobj = trials.values.shape[1]
    ok = trials.complete
    with figure(1, nobj, 3.8) as (fig, axes):
        for k in range(nobj):
            ax = axes.flat[k]
            v = trials.values[:, k]
            ax.plot(trials.number[ok], v[ok], "o", color="#1f77b4", ms=3.5, alpha=0.7, label="complete trial")
            if nobj == 1:
                ax.plot(trials.number, running_best(v, ok, minimize), color="#d62728", lw=1.3, label="best so far")
            bad = ~ok
            if np.any(bad):
                top = np.nanmax(v[ok]) if np.any(ok) else 1.0
                ax.plot(
                    trials.number[bad],
                    np.full(int(bad.sum()), top),
                    "x",
                    color="#7f7f7f",
                    ms=5,
                    label=f"failed or infeasible ({int(bad.sum())})",
                )
            finite = v[ok][np.isfinite(v[ok])]
            if finite.size and np.all(finite > 0) and finite.max() / finite.min() > 20:
                log_axis(ax)
            ax.set_xlabel("trial number")
            ax.set_ylabel(f"objective: {trials.objectives[k]}")
        legend(fig, axes)
        return Chart(
            fig,
            "Optimisation history",
            "Objective of each trial in the order they ran"
            + (", and the best so far." if nobj == 1 else "; one panel per objective.")
            + " Failed or infeasible trials (×) are drawn at the top of the range.",
        )


def importances(items: list[tuple[str, float, str]], objective: str) -> Chart | None:
    """Horizontal bars of the parameter importances."""
    if not items:
        return None
    names = [f"{n} ({m})" for n, _, m in items][::-1]
    left = 0.3 + 0.075 * max(len(n) for n in names)  # [in], about a character's width at 9 pt
    with figure(1, 1, 0.9 + 0.32 * len(items), left=left) as (fig, axes):
        ax = axes.flat[0]
        ax.barh(range(len(names)), [v for _, v, _ in items][::-1], color="#1f77b4")
        ax.set_yticks(range(len(names)), names)  # every bar named (the layer's locator would thin them)
        ax.set_xlim(0, 1)
        ax.set_xlabel(f"importance for {objective} [-]")
        ax.grid(True, axis="y", alpha=0)
        return Chart(
            fig,
            "Parameter importances",
            "How strongly each parameter goes with the objective over the complete trials: |rho| is the "
            "absolute Spearman rank correlation (numeric parameters), eta the correlation ratio of the "
            "objective's ranks between categories. A sensitivity over the sampled trials, not a variance "
            "decomposition.",
        )


def trial_front(trials: Trials) -> Chart | None:
    """The first two objectives of every complete trial with their Pareto front (multi-objective studies)."""
    if trials.values.shape[1] < 2:
        return None
    ok = trials.complete
    x, y = trials.values[ok, 0], trials.values[ok, 1]
    if x.size == 0:
        return None
    return tradeoff(
        {"trial": ("#1f77b4", x, y)},
        "Pareto front of the trials",
        f"Each point is a complete trial: {trials.objectives[0]} against {trials.objectives[1]}.",
    )

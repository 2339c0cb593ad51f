"""Files of a tuning study: ``best.json``, ``trials.csv`` and figures (all written atomically).

``best.json``::

    {"robot", "method", "scenario", "params": {factory keyword: value},
     "tuning": {trials, objective, aggregate, plants, seed, storage, study_name, best_trial, values, ...},
     "heldout": {"default": S, "tuned": S}}

where each ``S`` has ``n``, ``diverged``, ``rmse_median_rad``, ``rmse_p95_rad``, ``chattering_median``,
``effort_rms_median``, ``peak_torque_median``, ``saturation_median`` (per case the worst joint, then the
median or 95th percentile over the complete cases).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_path, atomic_write, output_errors
from fnftsm.tuning.objectives import ObjectiveSpec

__all__ = ["trial_state", "trials_csv", "write_figures", "write_trials_csv"]


def trial_state(trial: Any) -> str:
    """``complete``, ``infeasible`` (refused by the controller, with a reason), ``interrupted`` or ``running``."""
    name = trial.state.name
    if name == "COMPLETE":
        return "complete"
    if name == "FAIL":
        if "infeasible" in trial.user_attrs:
            return "infeasible"
        return "surplus" if trial.user_attrs.get("surplus") else "interrupted"
    return name.lower()


def write_trials_csv(path: Path, trials: Sequence[Any], spec: ObjectiveSpec, param_names: Sequence[str]) -> Path:
    """Write :func:`trials_csv` to ``path`` atomically."""
    return atomic_write(path, trials_csv(trials, spec, param_names))


def trials_csv(trials: Sequence[Any], spec: ObjectiveSpec, param_names: Sequence[str]) -> str:
    """One row per trial: number, state, values, parameters (space names), divergences, reason, duration."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        ["number", "state", *spec.value_names, *param_names, "diverged_cases", "divergence", "reason", "duration_s"]
    )
    for t in trials:
        values = list(t.values) if t.values is not None else [None] * spec.n_values
        div = t.user_attrs.get("diverged", [])
        writer.writerow(
            [
                t.number,
                trial_state(t),
                *values,
                *[t.params.get(n) for n in param_names],
                len(div),
                "; ".join(f"case {d['case']} at t = {d['time_s']:.4g} s: {d['reason']}" for d in div),
                t.user_attrs.get("infeasible", ""),
                None if t.duration is None else t.duration.total_seconds(),
            ]
        )
    return buf.getvalue()


def _save(fig: Any, path: Path, group: Any = None) -> Path:
    if group is not None:  # staged: renamed with the rest of the group (an error names the file, not its temporary)
        with output_errors(path):
            fig.savefig(group.path(path.name), dpi=110, format="png")
        return path
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def write_figures(out: Path, study: Any, spec: ObjectiveSpec, group: Any = None) -> list[str]:
    """``history.png`` (values and best so far), ``importances.png`` and, with several objectives, ``pareto.png``.

    With ``group`` (an :func:`~fnftsm._io.atomic_group` of ``out``) the figures are staged in it.

    Returns:
        The file names written (none without matplotlib; importances need two complete trials).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    complete = [t for t in study.get_trials(deepcopy=False) if t.state.name == "COMPLETE"]
    written = []
    names = spec.value_names
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.8 * len(names)), squeeze=False)
    for i, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
        ok = [all(c <= 0 for c in getattr(t, "constraints", {}).values()) for t in complete]
        xs = [t.number for t in complete]
        ys = [t.values[i] for t in complete]
        ax.plot(
            [x for x, k in zip(xs, ok, strict=True) if k],
            [y for y, k in zip(ys, ok, strict=True) if k],
            "o",
            ms=4,
            alpha=0.7,
            label="trial",
        )
        if not all(ok):
            ax.plot(
                [x for x, k in zip(xs, ok, strict=True) if not k],
                [y for y, k in zip(ys, ok, strict=True) if not k],
                "x",
                color="0.5",
                ms=5,
                label="breaks a constraint",
            )
        best, run = [], math.inf
        for y, k in zip(ys, ok, strict=True):
            run = min(run, y) if k else run
            best.append(run)
        if xs:
            ax.step(xs, best, where="post", color="C3", label="best so far (within the constraints)")
        if ys and min(ys) > 0:
            ax.set_yscale("log")
        ax.set_xlabel("trial")
        ax.set_ylabel(name)
        ax.legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title(f"optimisation history: {study.study_name}")
    fig.tight_layout()
    written.append(_save(fig, out / "history.png", group).name)
    plt.close(fig)
    if len(complete) >= 2:
        import warnings

        import optuna

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # optuna's notes on the evaluator's conventions
                imp = optuna.importance.get_param_importances(study, target=(lambda t: t.values[0]))
        except (RuntimeError, ValueError, ZeroDivisionError):  # e.g. no variation among the trials
            imp = {}
        if imp:
            fig, ax = plt.subplots(figsize=(6, 0.4 * len(imp) + 1.2))
            ax.barh(list(imp)[::-1], list(imp.values())[::-1])
            ax.set_xlabel(f"importance for {names[0]} (optuna.importance)")
            fig.tight_layout()
            written.append(_save(fig, out / "importances.png", group).name)
            plt.close(fig)
    if spec.multi and complete:
        front = {t.number for t in study.best_trials}
        fig, ax = plt.subplots(figsize=(6, 4.5))
        xs = [t.values[0] for t in complete]
        ys = [t.values[1] for t in complete]
        ax.scatter(xs, ys, s=14, c="0.6", label="trials")
        pf = sorted((t.values[0], t.values[1]) for t in complete if t.number in front)
        ax.plot([p[0] for p in pf], [p[1] for p in pf], "o-", color="C3", label="Pareto front")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        if min(xs) > 0 and min(ys) > 0:
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.legend()
        fig.tight_layout()
        written.append(_save(fig, out / "pareto.png", group).name)
        plt.close(fig)
    return written

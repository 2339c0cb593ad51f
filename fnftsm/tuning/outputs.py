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

from fnftsm._io import atomic_path, atomic_write
from fnftsm.tuning.objectives import ObjectiveSpec

__all__ = ["trial_state", "write_figures", "write_trials_csv"]


def trial_state(trial: Any) -> str:
    """``complete``, ``infeasible`` (refused by the controller, with a reason), ``interrupted`` or ``running``."""
    name = trial.state.name
    if name == "COMPLETE":
        return "complete"
    if name == "FAIL":
        return "infeasible" if "infeasible" in trial.user_attrs else "interrupted"
    return name.lower()


def write_trials_csv(path: Path, trials: Sequence[Any], spec: ObjectiveSpec, param_names: Sequence[str]) -> Path:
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
    return atomic_write(path, buf.getvalue())


def _importances(trials_csv: Path, spec: ObjectiveSpec, study: Any) -> list[tuple[str, float, str]]:
    """The importances the report draws (:func:`fnftsm.report.analysis.param_importances`), from ``trials.csv``.

    One measure for ``importances.png`` and the report's chart: the figure drew Optuna's fANOVA importances
    and the report Spearman's |rho| under the same title, and they ranked the parameters differently.
    """
    from fnftsm.report.analysis import param_importances, parse_trials

    params = list(dict.fromkeys(k for t in study.get_trials(deepcopy=False) for k in t.params))
    with open(trials_csv, newline="", encoding="utf-8") as fh:  # the file write_trials_csv just wrote
        rows = list(csv.DictReader(fh))
    return param_importances(parse_trials(rows, spec.value_names, params))


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def write_figures(out: Path, study: Any, spec: ObjectiveSpec) -> list[str]:
    """``history.png`` (values and best so far), ``importances.png`` and, with several objectives, ``pareto.png``.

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
    written.append(_save(fig, out / "history.png").name)
    plt.close(fig)
    imp = _importances(out / "trials.csv", spec, study)
    if imp:
        labels = [f"{n} ({m})" for n, _, m in imp][::-1]
        fig, ax = plt.subplots(figsize=(6, 0.4 * len(imp) + 1.2))
        ax.barh(range(len(imp)), [v for _, v, _ in imp][::-1])
        ax.set_yticks(range(len(imp)), labels)
        ax.set_xlim(0, 1)
        ax.set_xlabel(f"importance for {names[0]} [-]: |rho| (Spearman) or eta (categories), as the report")
        fig.tight_layout()
        written.append(_save(fig, out / "importances.png").name)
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
        written.append(_save(fig, out / "pareto.png").name)
        plt.close(fig)
    return written

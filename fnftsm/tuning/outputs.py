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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_path, atomic_write, output_errors
from fnftsm.tuning.objectives import ObjectiveSpec

__all__ = ["save_png", "trial_state", "trials_csv", "write_figures", "write_trials_csv"]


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


def save_png(fig: Any, path: Path, dpi: int = 110, group: Any = None) -> Path:
    """Write a figure of the figure layer as PNG, atomically (staged in ``group``, an atomic group, if given)."""
    if group is not None:  # renamed with the rest of the group (an error names the file, not its temporary)
        with output_errors(path):
            fig.savefig(group.path(path.name), dpi=dpi, format="png")
        return path
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return path


def write_figures(
    out: Path, spec: ObjectiveSpec, param_names: Sequence[str], trials_text: str, group: Any = None
) -> list[str]:
    """``history.png``, ``importances.png`` and, with several objectives, ``pareto.png`` of a ``trials.csv`` text.

    The figures are the report's (:mod:`fnftsm.figures.studies`), drawn from the trials file being written
    (``trials_text``, :func:`trials_csv`'s). With ``group`` (an :func:`~fnftsm._io.atomic_group` of ``out``)
    the figures are staged in it.

    Returns:
        The file names written (none without matplotlib; importances need three complete trials).
    """
    from fnftsm.errors import MissingDependencyError
    from fnftsm.figures import studies as charts
    from fnftsm.figures.analysis import param_importances, parse_trials
    from fnftsm.figures.base import require_matplotlib

    try:
        require_matplotlib()
    except MissingDependencyError:
        return []
    rows = list(csv.DictReader(io.StringIO(trials_text)))
    trials = parse_trials(rows, spec.value_names, param_names)
    drawn = {
        "history.png": charts.history(trials),
        "importances.png": charts.importances(param_importances(trials), spec.value_names[0]),
        "pareto.png": charts.trial_front(trials),
    }
    return [save_png(chart.figure, out / name, group=group).name for name, chart in drawn.items() if chart is not None]

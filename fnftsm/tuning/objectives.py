"""Objectives of a tuning study, computed from :mod:`fnftsm.metrics`, and their robust aggregation.

Every objective is minimised. Per case it is the worst joint's value of a metric of the run's record
(``fnftsm.metrics.summary``); over the K cases of a trial (sampled plants and noise seeds) it is
aggregated by ``mean``, ``worst`` (the largest) or ``cvar`` (the mean of the worst ``ceil((1 - level) K)``
cases, level 0.75 by default). A diverged case counts as the objective's stated penalty.

An objective specification is one of:

- a name, ``"rmse"``: one objective;
- names separated by commas, ``"rmse,chattering"``: several objectives at once (a Pareto front);
- weighted names, ``"rmse=1,chattering=1e-6"``: one weighted sum.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fnftsm.errors import ParameterError

__all__ = ["AGGREGATES", "OBJECTIVES", "Objective", "ObjectiveSpec", "aggregate", "case_values", "parse_objective"]


@dataclass(frozen=True)
class Objective:
    """One metric to minimise.

    Args:
        name: the name used on the command line.
        key: the key of :func:`fnftsm.metrics.summary` (``{t0}`` is the window start, formatted ``{:g}``).
        unit: its unit.
        penalty: the value a diverged case counts as (far above any stable run's value).
        description: one line for the docs.
    """

    name: str
    key: str
    unit: str
    penalty: float
    description: str


#: Objective name -> definition.
OBJECTIVES: dict[str, Objective] = {
    o.name: o
    for o in (
        Objective("rmse", "rmse_after_{t0}s_rad", "rad", 1.0, "RMSE of the tracking error after t0, worst joint"),
        Objective("iae", "iae_rad_s", "rad s", 100.0, "integral of |e| over the run, worst joint"),
        Objective("max_error", "max_abs_error_after_{t0}s_rad", "rad", 10.0, "largest |e| after t0, worst joint"),
        Objective("chattering", "chattering_Nm_per_s", "N m/s", 1e9, "torque variation per second, worst joint"),
        Objective("effort", "torque_rms_Nm", "N m", 1e6, "RMS applied torque, worst joint"),
        Objective("peak_torque", "torque_peak_Nm", "N m", 1e6, "peak applied torque, worst joint"),
        Objective("saturation", "saturation_fraction", "-", 1.0, "fraction of samples saturated, worst joint"),
        Objective("task_rmse", "task_rmse_after_{t0}s_mm", "mm", 1e4, "tool position RMSE after t0 (needs a path)"),
        Objective("task_max", "task_max_after_{t0}s_mm", "mm", 1e4, "largest tool position error after t0 (path)"),
    )
}

#: Aggregations over the cases of a trial.
AGGREGATES = ("mean", "worst", "cvar")


def _unknown(name: str) -> ParameterError:
    return ParameterError(f"objective {name!r} is unknown; valid objectives: {', '.join(OBJECTIVES)}")


@dataclass(frozen=True)
class ObjectiveSpec:
    """Parsed objective specification: the objectives, their weights (a weighted sum) or None (Pareto)."""

    names: tuple[str, ...]
    weights: tuple[float, ...] | None = None

    @property
    def n_values(self) -> int:
        """Number of values a trial reports (1 for a single or weighted objective)."""
        return 1 if self.weights is not None or len(self.names) == 1 else len(self.names)

    @property
    def multi(self) -> bool:
        """Whether the study is multi-objective (a Pareto front)."""
        return self.n_values > 1

    @property
    def value_names(self) -> list[str]:
        """Names of the values a trial reports."""
        return [self.text()] if self.n_values == 1 else list(self.names)

    def text(self) -> str:
        """The canonical specification string (what a study stores)."""
        if self.weights is None:
            return ",".join(self.names)
        return ",".join(f"{n}={w:g}" for n, w in zip(self.names, self.weights, strict=True))

    def combine(self, per_objective: Mapping[str, float]) -> list[float]:
        """The trial's values from the aggregated value of each objective."""
        if self.weights is not None:
            return [float(sum(w * per_objective[n] for n, w in zip(self.names, self.weights, strict=True)))]
        return [float(per_objective[n]) for n in self.names]


def parse_objective(text: str) -> ObjectiveSpec:
    """Parse ``"rmse"``, ``"rmse,chattering"`` or ``"rmse=1,chattering=1e-6"``; unknown names list the valid ones."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise ParameterError(f"objective = {text!r} is empty; valid objectives: {', '.join(OBJECTIVES)}")
    weighted = ["=" in p for p in parts]
    if any(weighted) and not all(weighted):
        raise ParameterError(
            f"objective = {text!r} mixes weighted and plain names; write 'rmse=1,chattering=1e-6' (a weighted "
            "sum) or 'rmse,chattering' (a Pareto front)"
        )
    names, weights = [], []
    for p in parts:
        name, _, w = p.partition("=")
        name = name.strip()
        if name not in OBJECTIVES:
            raise _unknown(name)
        names.append(name)
        if w:
            try:
                weights.append(float(w))
            except ValueError as exc:
                raise ParameterError(f"weight {w!r} of objective {name!r} must be a number") from exc
            if not math.isfinite(weights[-1]) or weights[-1] < 0:
                raise ParameterError(f"weight {w!r} of objective {name!r} must be a finite number >= 0")
    if len(set(names)) != len(names):
        raise ParameterError(f"objective = {text!r} names an objective twice")
    return ObjectiveSpec(tuple(names), tuple(weights) if any(weighted) else None)


def case_values(record: Mapping[str, Any], names: Sequence[str], t0: float) -> dict[str, float]:
    """Each objective's value for one case record (worst joint); a diverged case gives the penalties."""
    if record.get("status") != "complete" or record.get("metrics") is None:
        return {n: OBJECTIVES[n].penalty for n in names}
    m = record["metrics"]
    out = {}
    for n in names:
        key = OBJECTIVES[n].key.format(t0=f"{float(t0):g}")
        if key not in m:
            raise ParameterError(
                f"objective {n!r} needs the metric {key!r}, which this run does not have"
                + ("; task objectives need a tool path (--path)" if n.startswith("task_") else "")
            )
        vals = m[key] if isinstance(m[key], list) else [m[key]]  # task metrics are one number per run
        finite = [float(v) for v in vals if v is not None and math.isfinite(v)]
        out[n] = max(finite) if len(finite) == len(vals) else OBJECTIVES[n].penalty
    return out


def aggregate(values: Sequence[float], how: str = "mean", level: float = 0.75) -> float:
    """Aggregate one objective over a trial's cases: ``mean``, ``worst`` or ``cvar`` at ``level``."""
    if how not in AGGREGATES:
        raise ParameterError(f"aggregate = {how!r} is unknown; valid: {', '.join(AGGREGATES)}")
    x = np.sort(np.asarray(values, dtype=float))[::-1]
    if x.size == 0:
        raise ParameterError("aggregate needs at least one case value")
    if how == "mean":
        return float(x.mean())
    if how == "worst":
        return float(x[0])
    if not 0.0 <= level < 1.0:
        raise ParameterError(f"cvar level = {level!r} must satisfy 0 <= level < 1 (e.g. 0.75)")
    k = max(1, math.ceil((1.0 - level) * x.size))
    return float(x[:k].mean())

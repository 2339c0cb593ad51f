"""The outcome of a study: its records, its design, and aggregate statistics of every metric.

Aggregates are over the *complete* runs: a diverged run has no metrics and is counted in
``fraction_diverged`` instead. Per-joint metrics are aggregated per joint; a metric that is None
in a record (e.g. a band never reached) is left out of that joint's statistics, and ``n`` says how
many values each statistic is over.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm.errors import ParameterError
from fnftsm.studies.case import Case

__all__ = ["PERCENTILES", "StudyResult", "aggregate"]

#: Percentiles reported by :func:`aggregate` [%].
PERCENTILES = (5, 50, 95)

# Metrics shown by StudyResult.table(); "{t0}" is the window start of the study's cases.
_TABLE_METRICS = (
    "first_reach_s",
    "settling_s",
    "rmse_after_{t0}s_rad",
    "max_abs_error_rad",
    "torque_rms_Nm",
    "torque_peak_Nm",
    "chattering_Nm_per_s",
)


def _per_joint_keys(records: list[dict[str, Any]]) -> list[str]:
    keys: dict[str, None] = {}
    for rec in records:
        for k, v in (rec.get("metrics") or {}).items():
            if isinstance(v, list):
                keys[k] = None
    return list(keys)


def metric_values(records: list[dict[str, Any]], metric: str) -> NDArray[np.float64]:
    """One metric of every record, shape (n_records, nv); NaN where a record has no value.

    Raises:
        ParameterError: no record has this metric.
    """
    rows = [(rec.get("metrics") or {}).get(metric) for rec in records]
    widths = {len(r) for r in rows if isinstance(r, list)}
    if not widths:
        valid = ", ".join(_per_joint_keys(records)) or "none (no complete run)"
        raise ParameterError(f"metric {metric!r} is in no record; per-joint metrics: {valid}")
    if len(widths) > 1:
        raise ParameterError(f"metric {metric!r} has different joint counts across records: {sorted(widths)}")
    nv = widths.pop()
    out = np.full((len(rows), nv), np.nan)
    for i, r in enumerate(rows):
        if isinstance(r, list):
            out[i] = [np.nan if x is None else float(x) for x in r]
    return out


def _clean(x: NDArray[np.float64]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(x, dtype=float).tolist()]


def aggregate(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Statistics of every per-joint metric over the complete records, and run counts.

    Per metric and joint: ``n`` (values present), ``mean``, ``std`` (sample standard deviation,
    ddof = 1; None for n < 2), ``min``, ``p5``, ``p50``, ``p95``, ``max`` (numpy's linear
    percentiles), each a per-joint list with None where no value exists.

    Returns:
        ``{"n_runs", "n_complete", "n_diverged", "n_error", "fraction_diverged", "metrics"}``.
    """
    complete = [r for r in records if r.get("status") == "complete"]
    n_div = sum(r.get("status") == "diverged" for r in records)
    stats: dict[str, Any] = {}
    for key in _per_joint_keys(complete):
        x = metric_values(complete, key)
        n = np.sum(np.isfinite(x), axis=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN joints give NaN, stored as None
            entry: dict[str, Any] = {
                "n": n.astype(int).tolist(),
                "mean": _clean(np.nanmean(x, axis=0)),
                "std": _clean(np.where(n >= 2, np.nanstd(x, axis=0, ddof=1), np.nan)),
                "min": _clean(np.nanmin(x, axis=0)),
            }
            for p in PERCENTILES:
                entry[f"p{p}"] = _clean(np.nanpercentile(x, p, axis=0))
            entry["max"] = _clean(np.nanmax(x, axis=0))
        stats[key] = entry
    n_runs = len(records)
    return {
        "n_runs": n_runs,
        "n_complete": len(complete),
        "n_diverged": n_div,
        "n_error": sum(r.get("status") == "error" for r in records),
        "fraction_diverged": n_div / n_runs if n_runs else 0.0,
        "metrics": stats,
    }


def _fmt(x: Any) -> str:
    return "-" if x is None else f"{x:.3g}"


@dataclass
class StudyResult:
    """Records of a study (one per case, in design order), its design and its aggregate.

    Attributes:
        kind: ``"monte_carlo"``, ``"sweep"`` or ``"batch"``.
        records: one record per case (:func:`~fnftsm.studies.run_case`'s layout, plus ``index``
            and, for designed studies, ``varied``: what differs between the cases).
        design: how the cases were made (base case, seed and bounds, or grid).
        executor: description of the executor that ran them.
        wall_time_s: wall time of the whole study [s].
    """

    kind: str
    records: list[dict[str, Any]]
    design: dict[str, Any] = field(default_factory=dict)
    executor: str = "serial"
    wall_time_s: float = 0.0

    @property
    def aggregate(self) -> dict[str, Any]:
        """:func:`aggregate` of the records."""
        return aggregate(self.records)

    def values(self, metric: str) -> NDArray[np.float64]:
        """One per-joint metric of every record, shape (n_records, nv), NaN where absent."""
        return metric_values(self.records, metric)

    def cases(self) -> list[Case]:
        """The cases, rebuilt from the records (to re-run some of them)."""
        return [Case.from_dict(r["case"]) for r in self.records]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly content (full :class:`~fnftsm.result.Result` objects are left out)."""
        return {
            "kind": self.kind,
            "design": self.design,
            "executor": self.executor,
            "wall_time_s": self.wall_time_s,
            "aggregate": self.aggregate,
            "records": [{k: v for k, v in r.items() if k != "result"} for r in self.records],
        }

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as strict JSON (NaN is stored as None) and return the path."""
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False))
        return out

    @classmethod
    def from_json(cls, path: str | Path) -> StudyResult:
        """Read a file written by :meth:`to_json`."""
        data = json.loads(Path(path).read_text())
        return cls(data["kind"], data["records"], data["design"], data["executor"], data["wall_time_s"])

    def _metric_names(self, metrics: list[str] | None) -> list[str]:
        if metrics is not None:
            return list(metrics)
        t0s = {r["case"]["metric_t0"] for r in self.records}
        tag = f"{float(t0s.pop()):g}" if len(t0s) == 1 else "2"
        return [m.format(t0=tag) for m in _TABLE_METRICS]

    def table(self, metrics: list[str] | None = None) -> str:
        """A markdown table: the aggregate per metric and joint, or for a sweep one row per grid point.

        Args:
            metrics: metric names (default: band times, RMSE after t0, max error, torque RMS and
                peak, chattering).
        """
        names = self._metric_names(metrics)
        agg = self.aggregate
        foot = (
            f"{agg['n_runs']} runs: {agg['n_complete']} complete, {agg['n_diverged']} diverged "
            f"({100 * agg['fraction_diverged']:.1f} %), {agg['n_error']} errors; executor {self.executor}, "
            f"wall time {self.wall_time_s:.2f} s"
        )
        if self.kind == "sweep":
            params = list(self.design.get("grid", {}))
            head = [*params, "status", *names]
            lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for rec in self.records:
                cells = [str(rec.get("varied", {}).get(p)) for p in params]
                cells.append(rec["status"])
                m = rec.get("metrics") or {}
                cells += [", ".join(_fmt(x) for x in m[n]) if isinstance(m.get(n), list) else "-" for n in names]
                lines.append("| " + " | ".join(cells) + " |")
            return "\n".join([*lines, "", foot])
        cols = ["mean", "std", "min", *(f"p{p}" for p in PERCENTILES), "max", "n"]
        lines = ["| metric | joint | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
        for name in names:
            entry = agg["metrics"].get(name)
            if entry is None:
                continue
            for j in range(len(entry["n"])):
                cells = [_fmt(entry[c][j]) if c != "n" else str(entry["n"][j]) for c in cols]
                lines.append(f"| {name} | {j + 1} | " + " | ".join(cells) + " |")
        return "\n".join([*lines, "", foot])

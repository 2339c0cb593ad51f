"""The outcome of a study: its records, its design, and aggregate statistics of every metric.

Aggregates are over the *complete* runs: a diverged run has no metrics and is counted in
``fraction_diverged`` instead. Per-joint metrics are aggregated per joint; a metric that is None
in a record (e.g. a band never reached) is left out of that joint's statistics, and ``n`` says how
many values each statistic is over.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm._io import append_line, atomic_write, atomic_write_json, read_input_text
from fnftsm.errors import InputFileError, ParameterError, StudyFileError
from fnftsm.studies.case import Case

__all__ = ["PERCENTILES", "StudyJournal", "StudyResult", "aggregate"]

_STUDY_KEYS = ("kind", "records", "design", "executor", "wall_time_s")
_JOURNAL_MARK = "fnftsm_study_journal"
_JOURNAL_VERSION = 1

#: Largest study file or journal read [bytes] (1 GiB: a record takes about 1 kB, so about a million cases).
MAX_STUDY_BYTES = 2**30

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
        """Write :meth:`to_dict` as strict JSON (NaN is stored as None), atomically, and return the path."""
        return atomic_write_json(path, self.to_dict(), indent=1)

    @classmethod
    def from_json(cls, path: str | Path) -> StudyResult:
        """Read a file written by :meth:`to_json`.

        Raises:
            StudyFileError: the file is missing, is not JSON, or lacks a study's keys (each named).
        """
        p = Path(path)
        try:
            text = read_input_text(p, "study file", limit=MAX_STUDY_BYTES)
        except FileNotFoundError as exc:
            raise StudyFileError(p, "does not exist") from exc
        except InputFileError:
            raise
        except (OSError, UnicodeDecodeError) as exc:
            raise StudyFileError(p, f"cannot be read ({exc})") from exc
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise StudyFileError(p, f"is not valid JSON ({exc})") from exc
        if not isinstance(data, dict):
            raise StudyFileError(p, f"holds a {type(data).__name__}, not a study object")
        missing = [k for k in _STUDY_KEYS if k not in data]
        if missing:
            raise StudyFileError(p, f"is incomplete: missing {', '.join(missing)}")
        records = data["records"]
        if not isinstance(records, list) or not all(isinstance(r, dict) and "case" in r for r in records):
            raise StudyFileError(p, "has a 'records' entry that is not a list of records with a 'case'")
        return cls(data["kind"], records, data["design"], data["executor"], data["wall_time_s"])

    @classmethod
    def from_journal(cls, path: str | Path) -> StudyResult:
        """The study so far from a journal (:class:`StudyJournal`): finished records, in design order.

        Raises:
            StudyFileError: the journal is missing or malformed.
        """
        header, records = StudyJournal.read(path)
        return cls(header["kind"], [records[i] for i in sorted(records)], header["design"], "journal", 0.0)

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


def _digest(cases: Sequence[Case]) -> str:
    text = json.dumps([c.to_dict() for c in cases], sort_keys=True, allow_nan=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class StudyJournal:
    """Append-only record of a study's finished cases, one JSON line each, to resume it after an interrupt.

    The first line is a header naming the study (kind, design, and a SHA-256 digest of every case's
    description); each further line is one finished record (``complete`` or ``diverged``; error records
    are written too but run again on resume). A line is appended with one ``write`` on a file opened for
    appending and fsynced (:func:`fnftsm._io.append_line`), so a kill can at worst cut the last line,
    which the next run drops. Running the same study (same cases, same seeds) with the same journal
    skips every finished case and returns all records, nothing recomputed; a journal whose records are
    other cases is refused. A Monte Carlo study may grow (a larger ``n`` keeps the first samples' seeds).

    Args:
        path: the journal file (``.jsonl`` by convention).
        kind: the study's kind.
        design: its design.
        cases: its cases (their digest identifies the study).
    """

    def __init__(self, path: str | Path, kind: str, design: dict[str, Any], cases: Sequence[Case]) -> None:
        self.path = Path(path)
        self.header = {
            _JOURNAL_MARK: _JOURNAL_VERSION,
            "kind": kind,
            "design": design,
            "n_cases": len(cases),
            "cases_digest": _digest(cases),
        }
        self.records: dict[int, dict[str, Any]] = {}
        if self.path.exists():
            header, records = self.read(self.path)
            mine = {i: json.dumps(c.to_dict(), sort_keys=True, default=str) for i, c in enumerate(cases)}
            foreign = [
                i for i, r in records.items() if mine.get(i) != json.dumps(r.get("case"), sort_keys=True, default=str)
            ]
            if header.get("kind") != kind or foreign:
                what = f"case {foreign[0]} differs" if foreign else f"it is a {header.get('kind')} study"
                raise StudyFileError(
                    self.path,
                    f"belongs to another study ({what}: other cases, seeds or size)",
                    "pass another journal path, or delete this file to start over",
                )
            self.records = {i: r for i, r in records.items() if r.get("status") != "error"}
        # Rewrite it whole (atomically): drops a line cut by a kill and the error records that run again.
        lines = [json.dumps(self.header, allow_nan=False)]
        lines += [json.dumps(self.records[i], allow_nan=False) for i in sorted(self.records)]
        atomic_write(self.path, "\n".join(lines) + "\n")

    @property
    def done(self) -> set[int]:
        """Indices of the cases already finished."""
        return set(self.records)

    def append(self, record: dict[str, Any]) -> None:
        """Append one finished record (its ``result``, if any, is left out)."""
        clean = {k: v for k, v in record.items() if k != "result"}
        append_line(self.path, json.dumps(clean, allow_nan=False))
        self.records[int(record["index"])] = clean

    @staticmethod
    def read(path: str | Path) -> tuple[dict[str, Any], dict[int, dict[str, Any]]]:
        """The header and the records by index of a journal; a cut last line is dropped.

        Raises:
            StudyFileError: missing file, no header, or a malformed line other than the last.
        """
        p = Path(path)
        try:
            lines = read_input_text(p, "study journal", limit=MAX_STUDY_BYTES).split("\n")
        except FileNotFoundError as exc:
            raise StudyFileError(p, "does not exist", "pass the journal path the study wrote") from exc
        except InputFileError:
            raise
        except (OSError, UnicodeDecodeError) as exc:
            raise StudyFileError(p, f"cannot be read ({exc})", "pass the journal path the study wrote") from exc
        complete = lines[:-1]  # text after the last newline is a line cut by a kill (or empty)
        fix = "delete it to start the study over"
        try:
            header = json.loads(complete[0]) if complete else None
        except json.JSONDecodeError:
            header = None
        if not isinstance(header, dict) or header.get(_JOURNAL_MARK) != _JOURNAL_VERSION:
            raise StudyFileError(p, "is not a study journal (no header line)", fix)
        records: dict[int, dict[str, Any]] = {}
        for n, line in enumerate(complete[1:], start=2):
            try:
                rec = json.loads(line)
                index = int(rec["index"])
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
                raise StudyFileError(p, f"line {n} is not a record ({exc})", fix) from exc
            records[index] = rec
        return header, records

"""What the report reads: the output directories (or files) of fnftsm's commands, recognised by their files.

=========================  ===========================================================
kind                       files
=========================  ===========================================================
``run``                    ``run.npz`` (a saved :class:`~fnftsm.Result`) and ``metrics.json``
                           (``python -m fnftsm simulate --out DIR``)
``paper``                  ``table1.json`` (+ ``table1_realistic.json``), ``method1.npz`` ...
                           ``method3.npz`` (``python examples/two_link.py --out DIR``)
``study``                  StudyResult JSON files (``StudyResult.to_json``, e.g.
                           ``examples/two_link_monte_carlo.py --out DIR``)
``tune``                   ``best.json`` (+ ``trials.csv``) (``python -m fnftsm tune --out DIR``)
``compare``                ``compare.json`` (``python -m fnftsm compare --out DIR``)
=========================  ===========================================================

A directory may hold several kinds; each becomes a section of the report. Every file is
checked as it is read: a truncated or corrupted file is a :class:`~fnftsm.errors.ReportInputError`
naming it and the command that rewrites it. Replay HTML files found in a directory (recognised
by the description fnftsm's recorder embeds) are shown with the section.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fnftsm._io import open_input, read_input_text
from fnftsm.errors import FnftsmError, InputFileError, ReportInputError
from fnftsm.result import Result

__all__ = [
    "CompareSource",
    "PaperSource",
    "RunSource",
    "Source",
    "StudySource",
    "TuneSource",
    "load_sources",
]

#: How to rewrite each kind's files (the "fix" of an error).
_FIX = {
    "run": "re-run python -m fnftsm simulate ... --out DIR to write it again",
    "paper": "re-run python examples/two_link.py --out DIR to write it again",
    "study": "re-run the study and write it with StudyResult.to_json",
    "tune": "re-run python -m fnftsm tune ... --out DIR (a study resumes where it stopped)",
    "compare": "re-run python -m fnftsm compare ... --out DIR",
}

_REPLAY_MARKER = 'id="fnftsm-replay-info"'
_REPORT_MARKER = 'name="generator" content="fnftsm report'
_STUDY_KINDS = ("monte_carlo", "sweep", "batch")


@dataclass
class RunSource:
    """One ``simulate`` run: the result and the metrics written beside it."""

    path: Path
    result: Result
    metrics: dict[str, Any] | None
    metrics_file: Path | None
    replays: list[Path] = field(default_factory=list)
    kind: str = "run"


@dataclass
class PaperSource:
    """The paper case: Table 1 (and the realistic table) and the three methods' runs."""

    path: Path
    table: dict[str, Any]
    realistic: dict[str, Any] | None
    results: dict[str, Result]
    replays: list[Path] = field(default_factory=list)
    kind: str = "paper"


@dataclass
class StudySource:
    """One or several studies (StudyResult JSON), by label."""

    path: Path
    studies: dict[str, dict[str, Any]]
    files: dict[str, Path]
    replays: list[Path] = field(default_factory=list)
    kind: str = "study"


@dataclass
class TuneSource:
    """A ``tune`` directory: ``best.json`` and the trials."""

    path: Path
    best: dict[str, Any]
    trials: list[dict[str, str]] | None
    trials_file: Path | None
    replays: list[Path] = field(default_factory=list)
    kind: str = "tune"
    #: the value columns of trials.csv (best.json's ``tuning.values``) and its parameter columns
    #: (``tuning.space_params``)
    objectives: list[str] = field(default_factory=list)
    param_names: list[str] = field(default_factory=list)


@dataclass
class CompareSource:
    """A ``compare`` directory: ``compare.json``."""

    path: Path
    data: dict[str, Any]
    replays: list[Path] = field(default_factory=list)
    kind: str = "compare"


Source = RunSource | PaperSource | StudySource | TuneSource | CompareSource


# ---------------------------------------------------------------------------- readers


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def read_json(path: Path, kind: str) -> Any:
    """Parse a JSON file; a missing, unreadable or corrupted file is an error naming it."""
    try:
        text = read_input_text(path, f"{kind} file")
    except InputFileError:
        raise
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportInputError(path, f"cannot be read ({_one_line(str(exc))})", _FIX[kind]) from exc
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ReportInputError(path, f"is not valid JSON ({_one_line(str(exc))}; truncated?)", _FIX[kind]) from exc


def read_result(path: Path, kind: str) -> Result:
    """Load a saved Result; a truncated or corrupted file is an error naming it."""
    try:
        return Result.load(path)
    except InputFileError:
        raise
    except (FnftsmError, OSError, ValueError, KeyError, EOFError) as exc:
        raise ReportInputError(path, f"is not a readable saved run ({_one_line(str(exc))[:300]})", _FIX[kind]) from exc


def _need(obj: Any, keys: tuple[str, ...], path: Path, kind: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise ReportInputError(path, f"holds a JSON {type(obj).__name__}, not an object", _FIX[kind])
    missing = [k for k in keys if k not in obj]
    if missing:
        raise ReportInputError(path, f"has no {', '.join(repr(k) for k in missing)} entry", _FIX[kind])
    return obj


def is_study(obj: Any) -> bool:
    """True for the content of a StudyResult JSON file."""
    return isinstance(obj, dict) and obj.get("kind") in _STUDY_KINDS and isinstance(obj.get("records"), list)


def is_replay_file(path: Path) -> bool:
    """True for a replay written by :func:`fnftsm.replay.record_replay` (its description is near the top)."""
    try:
        with open_input(path, "replay page", limit=float("inf")) as fh:
            head = fh.read(16384).decode("utf-8", "replace")
    except OSError:
        return False
    return _REPLAY_MARKER in head and _REPORT_MARKER not in head


#: The first columns of ``trials.csv`` (:func:`fnftsm.tuning.outputs.write_trials_csv`); then the values,
#: the parameters and :data:`TRIALS_TAIL`.
TRIALS_HEAD = ("number", "state")
TRIALS_TAIL = ("diverged_cases", "divergence", "reason", "duration_s")


def _read_trials(path: Path) -> list[dict[str, str]]:
    try:
        rows = list(csv.DictReader(io.StringIO(read_input_text(path, "trials.csv"), newline="")))
    except InputFileError:
        raise
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ReportInputError(path, f"cannot be read as CSV ({_one_line(str(exc))})", _FIX["tune"]) from exc
    if not rows:
        return []
    columns = set(rows[0])
    missing = [c for c in TRIALS_HEAD if c not in columns]
    if missing:
        raise ReportInputError(
            path,
            f"has no {', '.join(repr(c) for c in missing)} column (found {', '.join(sorted(columns))}); it is not the "
            "trials.csv of python -m fnftsm tune",
            _FIX["tune"],
        )
    if any(None in row or any(v is None for v in row.values()) for row in rows):
        raise ReportInputError(path, "has rows with a different number of fields (truncated?)", _FIX["tune"])
    return rows


# ---------------------------------------------------------------------------- per kind


def _study_label(data: dict[str, Any], path: Path) -> str:
    base = (data.get("design") or {}).get("base_case") or {}
    label = base.get("label") or base.get("controller")
    if not label and data["records"]:
        first = data["records"][0]
        label = first.get("label") or (first.get("case") or {}).get("controller")
    return str(label or path.stem)


def _check_study(data: Any, path: Path) -> dict[str, Any]:
    d = _need(data, ("kind", "records"), path, "study")
    for i, rec in enumerate(d["records"]):
        if not isinstance(rec, dict) or "status" not in rec or "case" not in rec:
            raise ReportInputError(path, f"record {i} has no 'status' and 'case'", _FIX["study"])
    d.setdefault("design", {})
    if "aggregate" not in d:
        from fnftsm.studies.study_result import aggregate

        d["aggregate"] = aggregate(d["records"])
    return d


def _paper(directory: Path) -> PaperSource:
    table_file = directory / "table1.json"
    table = _need(read_json(table_file, "paper"), ("assumptions", "methods"), table_file, "paper")
    realistic = None
    if (directory / "table1_realistic.json").exists():
        rf = directory / "table1_realistic.json"
        realistic = _need(read_json(rf, "paper"), ("assumptions", "methods"), rf, "paper")
    results: dict[str, Result] = {}
    for name in table["methods"]:
        npz = directory / f"{name}.npz"
        if npz.exists():
            results[name] = read_result(npz, "paper")
    return PaperSource(directory, table, realistic, results)


def _run(directory: Path) -> RunSource:
    result = read_result(directory / "run.npz", "run")
    mf = directory / "metrics.json"
    metrics = None
    if mf.exists():
        metrics = _need(read_json(mf, "run"), ("status",), mf, "run")
    return RunSource(directory, result, metrics, mf if metrics is not None else None)


def _tune(directory: Path) -> TuneSource:
    bf = directory / "best.json"
    best = _need(read_json(bf, "tune"), ("robot", "method", "params", "heldout"), bf, "tune")
    tf = directory / "trials.csv"
    trials = _read_trials(tf) if tf.exists() else None
    raw = best.get("tuning")
    tuning: dict[str, Any] = raw if isinstance(raw, dict) else {}
    objectives = [str(k) for k in (tuning.get("values") or {})]
    param_names = [str(k) for k in (tuning.get("space_params") or {})]
    if trials:
        if not objectives:
            raise ReportInputError(bf, "has no 'tuning.values' (the names of the trials' values)", _FIX["tune"])
        missing = [c for c in objectives + param_names if c not in trials[0]]
        if missing:
            raise ReportInputError(
                tf,
                f"has no column {', '.join(repr(c) for c in missing)} that {bf.name} names (tuning.values, "
                "tuning.space_params): the two files are from different studies",
                _FIX["tune"],
            )
    return TuneSource(
        directory, best, trials, tf if trials is not None else None, objectives=objectives, param_names=param_names
    )


def _compare(directory: Path) -> CompareSource:
    cf = directory / "compare.json"
    data = _need(read_json(cf, "compare"), ("rows",), cf, "compare")
    if not isinstance(data["rows"], list) or any(
        not isinstance(r, dict) or not {"robot", "method", "gains"} <= set(r) for r in data["rows"]
    ):
        raise ReportInputError(cf, "has rows without 'robot', 'method' and 'gains'", _FIX["compare"])
    return CompareSource(directory, data)


def _directory(directory: Path, exclude: set[Path]) -> list[Source]:
    found: list[Source] = []
    if (directory / "compare.json").exists():
        found.append(_compare(directory))
    if (directory / "best.json").exists():
        found.append(_tune(directory))
    if (directory / "table1.json").exists():
        found.append(_paper(directory))
    if (directory / "run.npz").exists():
        found.append(_run(directory))
    known = {"compare.json", "best.json", "table1.json", "table1_realistic.json", "metrics.json"}
    studies: dict[str, dict[str, Any]] = {}
    files: dict[str, Path] = {}
    for f in sorted(directory.glob("*.json")):
        if f.name in known:
            continue
        data = read_json(f, "study")
        if is_study(data):
            label = _study_label(data, f)
            while label in studies:
                label += "'"
            studies[label] = _check_study(data, f)
            files[label] = f
    if studies:
        found.append(StudySource(directory, studies, files))
    if not found:
        raise ReportInputError(
            directory,
            "holds nothing fnftsm wrote (looked for run.npz and metrics.json from simulate, table1.json from "
            "examples/two_link.py, best.json from tune, compare.json from compare, StudyResult JSON files)",
            "pass a directory written by one of these commands",
        )
    replays = sorted(p for p in directory.glob("*.htm*") if p.resolve() not in exclude and is_replay_file(p))
    for src in found:
        if src.kind in {"tune", "compare"} or (src.kind == "study" and len(found) == 1):
            src.replays = replays
    return found


def _file(path: Path) -> list[Source]:
    if path.suffix == ".npz":
        return [RunSource(path, read_result(path, "run"), None, None)]
    if path.suffix == ".json":
        if path.name in {"best.json", "compare.json", "table1.json", "metrics.json"}:  # read with their directory
            return _directory(path.parent, set())
        data = read_json(path, "study")
        if is_study(data):
            label = _study_label(data, path)
            return [StudySource(path, {label: _check_study(data, path)}, {label: path})]
    raise ReportInputError(
        path,
        "is not a file fnftsm wrote (a saved run .npz, a StudyResult JSON, or table1.json/best.json/compare.json)",
        "pass an output directory or one of these files",
    )


def load_sources(paths: list[str | os.PathLike[str]], exclude: list[Path] | None = None) -> list[Source]:
    """Read every input path (a directory or a file fnftsm wrote) into sources, in order.

    Args:
        paths: directories or files.
        exclude: files never to take for inputs (the report being written).

    Raises:
        ReportInputError: a path that does not exist, holds nothing fnftsm wrote, or whose files are
            truncated, corrupted or miss entries; the message names the file and the fix.
    """
    skip = {p.resolve() for p in (exclude or [])}
    out: list[Source] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise ReportInputError(path, "does not exist", "pass an output directory of an fnftsm command")
        out.extend(_directory(path, skip) if path.is_dir() else _file(path))
    return out

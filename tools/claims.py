r"""Measured claims of the README and the docs: each number quoted with a command comes from running that command.

A claim is a block of Markdown between ``<!-- claim: ID -->`` and ``<!-- /claim -->``. It holds the
exact command (in a code block, ``\`` continuations allowed) and prose quoting numbers. The record of
``ID`` in ``docs/data/claims.json`` holds the command as it was run, the numbers it gave, each as it is
quoted (``"8.3e-5"``), and when and on what it was measured.

- ``python tools/claims.py record ID 'COMMAND'`` runs COMMAND (one string, quoted as the docs show it) in a
  scratch directory, reads the
  numbers from what it wrote (by the command's kind: ``tune`` reads ``best.json``, ``compare`` reads
  ``compare.json``) and writes the record. Write the block's prose from the printed quotes.
- ``python tools/claims.py check`` (and ``tests/test_claims.py``) checks every block of the README and
  the docs: a record exists, the block's command is the record's character for character (after
  joining continuation lines), every number written in e-notation in the block's prose is one of the
  record's quotes and every quote appears in the prose; and the README quotes no e-notation number
  outside a claim block. A figure in a block (``![..](img/x.png)``) must be listed in the record with
  the SHA-256 of the file the command wrote.

So a sentence cannot keep a number its command no longer gives: re-record, and the prose must follow.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ROOT / "docs" / "data" / "claims.json"

_BLOCK = re.compile(r"<!--\s*claim:\s*([\w.-]+)\s*-->(.*?)<!--\s*/claim\s*-->", re.S)
_FENCE = re.compile(r"```[a-z]*\n(.*?)```", re.S)
_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")
#: A number written in e-notation (8.3e-5, 7.4e4): how the docs quote measured values.
_SCI = re.compile(r"(?<![\w.])\d+(?:\.\d+)?e[+-]?\d+(?![\w.])")
#: Inside a claim block also a decimal (0.55, 4.4): every such number must be measured.
_NUMBER = re.compile(r"(?<![\w.])(?:\d+\.\d+(?:e[+-]?\d+)?|\d+e[+-]?\d+)(?![\w.])")


def quote(x: float, digits: int = 2) -> str:
    """A measured value as the docs quote it: ``digits`` significant digits in e-notation (``8.3e-5``)."""
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def command_of(block: str) -> str | None:
    """The command of a claim block: its first fenced code block (lines joined), else its first inline code."""
    m = _FENCE.search(block)
    if m is None:
        inline = re.search(r"`([^`]+)`", block)
        return None if inline is None else inline.group(1).strip()
    return " ".join(line.strip().rstrip("\\").strip() for line in m.group(1).strip().splitlines())


def prose_of(block: str) -> str:
    """The block without its code blocks and inline code (what a reader takes as the numbers)."""
    return re.sub(r"`[^`]*`", " ", _FENCE.sub(" ", block))


# ----------------------------------------------------------------------------- extractors


def _held(values: dict[str, Any]) -> dict[str, str]:
    return {k: quote(v) for k, v in values.items() if isinstance(v, float)}


def _tune(out: Path | None, stdout: str) -> dict[str, Any]:
    assert out is not None
    best = json.loads((out / "best.json").read_text())
    held = best["heldout"]
    values = {
        "default_rmse": held["default"]["rmse_median_rad"],
        "tuned_rmse": held["tuned"]["rmse_median_rad"],
        "default_chattering": held["default"]["chattering_median"],
        "tuned_chattering": held["tuned"]["chattering_median"],
        "trials": best["tuning"]["trials"],
        "heldout_cases": held["tuned"]["n"],
    }
    return {"values": values, "quoted": _held(values), "figures": sorted(best["tuning"].get("figures", [])), "out": out}


def _compare(out: Path | None, stdout: str) -> dict[str, Any]:
    """A comparison's budget levels and every feasible row's held-out median of the objective.

    Keyed ``ROBOT/budgetI`` (the I-th level, lowest first) and ``ROBOT/METHOD/default`` or
    ``ROBOT/METHOD/budgetI``: the numbers a page shows in its tables (intervals and p-values are in
    ``compare.md`` beside them).
    """
    assert out is not None
    table = json.loads((out / "compare.json").read_text())
    values: dict[str, Any] = {"trials": table["trials"]}
    for robot, levels in table["budgets"].items():
        values.update({f"{robot}/budget{i}": float(v) for i, v in enumerate(levels)})
    for row in table["rows"]:
        if row.get("objective_median") is None:
            continue
        levels = table["budgets"][row["robot"]]
        cell = "default" if row["budget"] is None else f"budget{levels.index(row['budget']['value'])}"
        values[f"{row['robot']}/{row['method']}/{cell}"] = float(row["objective_median"])
    return {"values": values, "quoted": _held(values), "figures": sorted(p.name for p in out.glob("*.png")), "out": out}


def _table1(out: Path | None, stdout: str) -> dict[str, Any]:
    """The paper case's printed Table 1: the smallest and largest ratio to the paper's values."""
    table = stdout[stdout.index("| Table 1 (paper case)") :].split("\n\n")[0]
    ratios = [float(r) for r in re.findall(r"/ (\d+\.\d+)(?= \|)", table)]
    values = {"ratio_min": min(ratios), "ratio_max": max(ratios), "entries": len(ratios)}
    quoted = {"ratio_min": f"{min(ratios):.2g}", "ratio_max": f"{max(ratios):.2g}"}
    return {"values": values, "quoted": quoted, "figures": [], "out": out}


#: How the numbers are read from what a command printed or wrote, by the command it starts with.
EXTRACTORS: dict[str, Callable[[Path | None, str], dict[str, Any]]] = {
    "python -m fnftsm tune": _tune,
    "python -m fnftsm compare": _compare,
    "python examples/two_link.py": _table1,
}


def _out_dir(argv: list[str]) -> Path | None:
    for i, a in enumerate(argv):
        if a == "--out" and i + 1 < len(argv):
            return Path(argv[i + 1])
        if a.startswith("--out="):
            return Path(a.split("=", 1)[1])
    return None


def record(claim: str, command: str, keep: Path | None = None) -> dict[str, Any]:
    """Run ``command`` in a scratch directory and store what it gave as the record of ``claim``."""
    argv = shlex.split(command)
    kind = next((k for k in EXTRACTORS if argv[: len(k.split())] == k.split()), None)
    if kind is None:
        raise SystemExit(f"record runs commands that start with {', '.join(EXTRACTORS)}; not {command!r}")
    work = Path(tempfile.mkdtemp(prefix="fnftsm-claim-"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    if argv[1].endswith(".py"):
        argv[1] = str(ROOT / argv[1])
    start = time.monotonic()
    proc = subprocess.run([sys.executable, *argv[1:]], cwd=work, env=env, check=True, capture_output=True, text=True)
    wall = time.monotonic() - start
    out = _out_dir(argv)
    found = EXTRACTORS[kind](None if out is None else work / out, proc.stdout)
    figures = {name: hashlib.sha256((found["out"] / name).read_bytes()).hexdigest() for name in found["figures"]}
    entry = {
        "command": command,
        "values": found["values"],
        "quoted": found["quoted"],
        "figures": figures,
        "measured": _measured(wall),
    }
    _store(claim, entry)
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        for name in found["figures"]:
            shutil.copy2(found["out"] / name, keep / name)
    return entry


def figure(claim: str, command: str, writes: list[str]) -> dict[str, Any]:
    """Run ``command`` (in the checkout: it writes ``docs/img``) and record the SHA-256 of the files it wrote.

    ``VAR=value`` words in front of the command are set in its environment (as a shell does).
    """
    argv = shlex.split(command)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    while argv and re.fullmatch(r"[A-Z_][A-Z0-9_]*=.*", argv[0]):
        name, value = argv.pop(0).split("=", 1)
        env[name] = value
    if argv[:1] != ["python"]:
        raise SystemExit(f"figure runs a python command, not {command!r}")
    start = time.monotonic()
    subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, env=env, check=True)
    wall = time.monotonic() - start
    entry = {
        "command": command,
        "values": {},
        "quoted": {},
        "figures": {Path(w).name: hashlib.sha256((ROOT / w).read_bytes()).hexdigest() for w in writes},
        "measured": _measured(wall),
    }
    _store(claim, entry)
    return entry


def _measured(wall: float) -> dict[str, Any]:
    commit = subprocess.run(
        ["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    return {
        "date": datetime.date.today().isoformat(),
        "commit": commit or "unknown (not run from a git checkout)",
        "wall_time_s": round(wall, 1),
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
    }


def _store(claim: str, entry: dict[str, Any]) -> None:
    records = load()
    records[claim] = entry
    RECORDS.parent.mkdir(parents=True, exist_ok=True)
    RECORDS.write_text(json.dumps(records, indent=1, sort_keys=True) + "\n")


# ----------------------------------------------------------------------------- check

#: Figures of the docs still shown without a recorded command, and why (the issue-17 comparison
#: regenerates docs/compare.md with its measured sections and figures). Each must go, not grow.
PENDING = {
    "img/tune_ur5_method1_history.png": "docs/compare.md's tune section is re-measured with the issue-17 comparison",
}


def load(path: Path = RECORDS) -> dict[str, Any]:
    """The records (an empty table when the file does not exist yet)."""
    return json.loads(path.read_text()) if path.exists() else {}


def pages(root: Path = ROOT) -> list[Path]:
    """The README and every docs page."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def check_text(name: str, text: str, records: dict[str, Any], base: Path, *, readme: bool = False) -> list[str]:
    """The problems of one page: each claim block against its record (see the module docstring)."""
    problems: list[str] = []
    text = re.sub(r"````.*?````", " ", text, flags=re.S)  # examples of claim blocks (docs/develop.md) are not claims
    for m in _BLOCK.finditer(text):
        claim, block = m.group(1), m.group(2)
        rec = records.get(claim)
        if rec is None:
            problems.append(f"{name}: claim {claim!r} has no record in {RECORDS.relative_to(ROOT)}")
            continue
        cmd = command_of(block)
        if cmd != rec["command"]:
            problems.append(f"{name}: claim {claim!r} shows the command {cmd!r}, but {rec['command']!r} was measured")
        quoted = set(rec.get("quoted", {}).values())
        prose = prose_of(block)
        # a figure's caption may state its settings (t = 1.2 s); a claim with quotes owns every number
        shown = (_NUMBER if quoted else _SCI).findall(prose)
        problems += [
            f"{name}: claim {claim!r} quotes {x}, which its command did not give" for x in shown if x not in quoted
        ]
        problems += [f"{name}: claim {claim!r} leaves out the measured {q}" for q in sorted(quoted) if q not in shown]
        for image in _IMAGE.findall(block):
            digest = rec.get("figures", {}).get(Path(image).name)
            path = base / image
            if digest is None:
                problems.append(f"{name}: claim {claim!r} shows {image}, which its record does not list")
            elif not path.exists() or hashlib.sha256(path.read_bytes()).hexdigest() != digest:
                problems.append(f"{name}: {image} is not the figure claim {claim!r} recorded (re-record or copy it)")
    for image in _IMAGE.findall(_BLOCK.sub(" ", text)):
        if image not in PENDING:
            problems.append(f"{name}: {image} is shown without the command that made it (wrap it in a claim block)")
    if readme:
        outside = _SCI.findall(prose_of(_BLOCK.sub(" ", text)))
        problems += [f"{name}: {x} is quoted outside a claim block (wrap it with its command)" for x in outside]
    return problems


def check(root: Path = ROOT) -> list[str]:
    """Every problem of the README and the docs (empty when every claim holds)."""
    records = load(root / "docs" / "data" / "claims.json")
    problems: list[str] = []
    for page in pages(root):
        rel = page.relative_to(root)
        problems += check_text(
            str(rel), page.read_text(encoding="utf-8"), records, page.parent, readme=rel.name == "README.md"
        )
    return problems


def main(argv: list[str] | None = None) -> int:
    """``record ID -- COMMAND`` or ``check``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    rec = sub.add_parser("record", help="run a command and store its numbers as a claim's record")
    rec.add_argument("claim")
    rec.add_argument("--keep-figures", type=Path, default=None, help="copy the figures it wrote here (docs/img)")
    rec.add_argument("command", help="the command as one string, exactly as the docs show it")
    fig = sub.add_parser("figure", help="run a command that writes docs figures and record their SHA-256")
    fig.add_argument("claim")
    fig.add_argument("command", help="the command as one string, exactly as the docs show it")
    fig.add_argument("--writes", nargs="+", required=True, help="the files it writes, e.g. docs/img/x.png")
    sub.add_parser("check", help="check every claim block of the README and the docs")
    args = p.parse_args(argv)
    if args.what == "record":
        entry = record(args.claim, args.command, args.keep_figures)
        print(json.dumps({"quoted": entry["quoted"], "figures": entry["figures"]}, indent=1))
        return 0
    if args.what == "figure":
        print(json.dumps(figure(args.claim, args.command, args.writes)["figures"], indent=1))
        return 0
    problems = check()
    print("\n".join(problems) or "every claim holds")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

"""Resources a user value controls are bounded, and nothing is created where the user did not ask (issue 20).

Item 3: ``--workers`` / ``max_workers`` at most :data:`~fnftsm.studies.executor.MAX_WORKERS_PER_CPU` times the
CPUs, refused in one line before any process is forked. Item 4: a storage path whose directory does not exist
is refused in one line, and the directory is not created.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fnftsm.errors import ParameterError, StudyStorageError
from fnftsm.studies.executor import MAX_WORKERS_PER_CPU, check_workers, cpu_count

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)}
#: One worker more than the bound: refused (and harmless if it were not: a few processes).
OVER = MAX_WORKERS_PER_CPU * cpu_count() + 1
TUNE = ["tune", "--robot", "two_link", "--method", "ctc_pd", "--trials", "1", "--plants", "1", "--heldout", "1"]


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fnftsm", *args], env=ENV, cwd=cwd, capture_output=True, text=True, timeout=300
    )


def _one_line(text: str) -> str:
    lines = [x for x in text.splitlines() if x.strip()]
    assert "Traceback" not in text and len(lines) == 1, text
    return lines[0]


def test_workers_bound_in_the_library():
    """Every executor entry point refuses more than MAX_WORKERS_PER_CPU x the CPUs, naming value, bound and fix."""
    from fnftsm.studies import Case, execute
    from fnftsm.tuning import Evaluator

    bound = MAX_WORKERS_PER_CPU * cpu_count()
    assert check_workers(bound) == bound and check_workers(None) is None
    with pytest.raises(
        ParameterError, match=rf"max_workers = {OVER} is more than .* = {bound} .*give {bound} or fewer"
    ):
        case = Case(robot="two_link", controller="ctc_pd", duration=0.01, metric_t0=0.0)
        execute([case], executor="process", max_workers=OVER)
    with pytest.raises(ParameterError, match=rf"workers = {OVER} is more than"):
        Evaluator("process", workers=OVER)
    for bad in (0, -1, 2.5, "x", True):
        with pytest.raises(ParameterError, match="must be a positive integer"):
            check_workers(bad)


@pytest.mark.parametrize("command", ["tune", "table1"])
def test_workers_bound_on_the_command_line(tmp_path, command):
    """``--workers`` past the bound: exit 2, one line naming --workers, the value, the bound and the fix."""
    args = [*TUNE, "--executor", "process"] if command == "tune" else ["table1", "--quick", "--no-realistic"]
    proc = _cli([*args, "--workers", str(OVER), "--out", str(tmp_path / "out")], tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert f"--workers {OVER} is more than {MAX_WORKERS_PER_CPU} x {cpu_count()} CPUs" in line, line
    assert not (tmp_path / "out" / "study.db").exists()


@pytest.mark.parametrize("form", ["path", "url"])
def test_storage_in_a_missing_directory_is_refused_not_created(tmp_path, form):
    """``--storage MISSING/dir/x.db`` (a path or an sqlite:/// URL): one line naming the directory; nothing created."""
    target = tmp_path / "missing" / "dir" / "x.db"
    storage = str(target) if form == "path" else f"sqlite:///{target}"
    proc = _cli([*TUNE, "--storage", storage, "--out", str(tmp_path / "out")], tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert str(target.parent) in line and "does not exist" in line, line
    assert not (tmp_path / "missing").exists()


def test_storage_directory_check_in_the_library(tmp_path):
    """A Tuner on an SQLite file in a missing directory raises StudyStorageError when it opens the study."""
    pytest.importorskip("optuna")
    from fnftsm.tuning import Tuner, storage_url

    tuner = Tuner("two_link", "ctc_pd", "paper", storage=storage_url(tmp_path / "no" / "x.db", None))
    with pytest.raises(StudyStorageError, match="does not exist"):
        tuner.open_study()
    assert not (tmp_path / "no").exists()

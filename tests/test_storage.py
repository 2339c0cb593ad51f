"""Shared and failing storage: concurrent ``tune`` drivers on one study, a full disk during a resume (issue 20, 7).

Every check runs the real CLI in subprocesses on real storage: an SQLite file, a small tmpfs that fills up.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)}
NAME = "two_link-ctc_pd-short"


def _scenario(tmp_path: Path, duration: float = 0.25) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(f'base = "realistic"\nname = "short"\nduration = {duration}\nmetric_t0 = 0.1\n')
    return path


def _tune(tmp_path: Path, out: Path, storage: str, trials: int, duration: float = 0.25) -> list[str]:
    """The ``tune`` command of these tests: two_link, method ctc_pd, one plant, runs of ``duration`` s."""
    return [
        sys.executable, "-m", "fnftsm", "tune", "--robot", "two_link", "--method", "ctc_pd", "--trials", str(trials),
        "--plants", "1", "--heldout", "1", "--scenario", str(_scenario(tmp_path, duration)), "--storage", storage,
        "--out", str(out), "--no-progress",
    ]  # fmt: skip


def _states(url: str) -> list[str]:
    from fnftsm.tuning.outputs import trial_state

    return [trial_state(t) for t in optuna.load_study(study_name=NAME, storage=url).trials]


@pytest.mark.slow
def test_two_drivers_on_one_sqlite_study_end_with_exactly_n_trials(tmp_path):
    """Two ``tune --trials 12`` processes on one SQLite storage: 12 finished trials, the same best in both best.json.

    Each driver counts the finished and pending trials of every driver, and a trial asked past the budget
    (another driver took the last place) is withdrawn as ``surplus``. Before, each driver counted its own:
    two drivers with --trials 30 ended with 48 finished trials and best.json files that disagreed.
    """
    db = tmp_path / "study.db"
    procs = [
        subprocess.Popen(_tune(tmp_path, tmp_path / f"out{i}", str(db), 12), env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
        for i in range(2)
    ]  # fmt: skip
    for p in procs:
        assert p.wait(timeout=600) == 0, p.stderr.read() if p.stderr else ""
    states = _states(f"sqlite:///{db}")
    assert states.count("complete") + states.count("infeasible") == 12, states
    assert "running" not in states
    best = [json.loads((tmp_path / f"out{i}" / "best.json").read_text()) for i in range(2)]
    assert best[0]["params"] == best[1]["params"] and best[0]["tuning"]["best_trial"] == best[1]["tuning"]["best_trial"]
    assert best[0]["heldout"] == best[1]["heldout"]
    for b in best:
        assert b["tuning"]["complete"] + b["tuning"]["infeasible"] == 12


def test_a_trial_left_by_a_driver_killed_inside_ask_is_failed_after_the_grace_period(tmp_path):
    """A RUNNING trial with no owner (its driver died inside Optuna's ``ask``) is failed after the grace period.

    ``ask`` creates the trial before it samples it, so a driver killed there leaves a RUNNING trial with
    neither the owner (for the pid check) nor a heartbeat. Before, the other drivers counted it as pending
    and waited for it forever (a SIGKILL of one of two drivers hung the survivor that way). Now a driver
    that has seen it without an owner for ``grace_period`` s fails it and the study ends with exactly N.
    """
    from fnftsm.tuning import Evaluator, Tuner, storage_url

    grace, n = 2, 2
    tuner = Tuner("two_link", "ctc_pd", str(_scenario(tmp_path)), plants=1, grace_period=grace,
                  storage=storage_url(tmp_path / "study.db", None))  # fmt: skip
    with warnings.catch_warnings():  # Optuna: "heartbeat ... supposed to be used with Study.optimize"
        warnings.simplefilter("ignore", UserWarning)
        orphan = tuner.open_study().ask()  # what a driver killed inside ask leaves: RUNNING, no user attributes
    start = time.monotonic()
    with Evaluator() as ev:
        study = tuner.optimize(n, ev)
    assert time.monotonic() - start >= grace  # it waited the grace period for the orphan, not less
    assert study.trials[orphan.number].state.name == "FAIL"
    assert len(tuner.finished(study)) == n
    assert "running" not in _states(f"sqlite:///{tmp_path / 'study.db'}")


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 16 MB tmpfs mounted in the test's directory (root only: this is a real full disk, no mock)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mnt)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` to ENOSPC, then free ``leave`` bytes."""
    chunk = b"\0" * 65536
    with open(disk / "filler", "wb") as fh:
        try:
            while True:
                fh.write(chunk)
                fh.flush()
        except OSError:
            pass
    size = (disk / "filler").stat().st_size
    os.truncate(disk / "filler", max(0, size - leave))


@pytest.mark.slow
def test_full_disk_during_a_resume_keeps_every_earlier_output(tmp_path, small_disk):
    """A resume whose outputs do not fit: the earlier trials.csv, figures, best.json and report stay as they were.

    The study is on another disk, so the resume runs its new trials, and then the outputs fail on the full
    tmpfs. They are written as one group (all new or all old); the error is one line naming the file. Before,
    a new trials.csv (written first) stood beside the earlier best.json, figures and report.
    """
    out = small_disk / "out"
    storage = str(tmp_path / "study.db")
    first = subprocess.run(_tune(tmp_path, out, storage, 2), env=ENV, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert {"trials.csv", "best.json", "history.png", "report.html"} <= set(before)
    _fill(small_disk, 8192)  # room for a trials.csv of a few rows, not for a figure
    again = subprocess.run(_tune(tmp_path, out, storage, 4), env=ENV, capture_output=True, text=True, timeout=600)
    assert again.returncode == 2, again.stderr
    lines = [x for x in again.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in again.stderr, again.stderr
    assert str(out) in lines[0] and ".png" in lines[0] and "No space left" in lines[0], lines[0]
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before  # no temporary left, no file replaced
    assert _states(f"sqlite:///{storage}").count("complete") == 4  # the new trials are stored

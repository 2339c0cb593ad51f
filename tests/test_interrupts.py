"""Signals: one stop request (SIGINT/SIGTERM) read at safe points by simulations, studies and tuning.

A signal is delivered for real (``os.kill`` of this process or of a CLI subprocess) at the moment under
test: inside an Optuna storage call, during a serial tuning case, while a study runs. What is checked is
what stays behind: the exit status (130 / 143), no trial left ``RUNNING``, the finished work kept.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from dataclasses import replace

import pytest

from fnftsm.cli._common import interrupt_status
from fnftsm.result import Result
from fnftsm.scenarios import get_scenario
from fnftsm.tuning import Evaluator, Tuner, storage_url

optuna = pytest.importorskip("optuna")

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")

#: The realistic conditions on 0.25 s runs: a trial takes a fraction of a second.
SHORT = replace(get_scenario("realistic"), name="short", duration=0.25, metric_t0=0.1)


@pytest.fixture
def cli_sigterm():
    """SIGTERM handled as the CLI handles it for a command's duration (it raises Terminated)."""
    from fnftsm.cli import _terminate

    previous = signal.signal(signal.SIGTERM, _terminate)
    yield
    signal.signal(signal.SIGTERM, previous)


def test_sigterm_inside_a_storage_call_leaves_no_running_trial(tmp_path, monkeypatch, cli_sigterm):
    """SIGTERM that lands inside Optuna's ``ask`` (the new trial just committed) stops the study cleanly.

    The signal is sent from inside the storage's ``_create_new_trial`` of trial 2 (the third call: the
    default gains' trial is created when it is queued), the moment where an interrupt raised by the
    handler left the new trial ``RUNNING`` and invisible to the driver (issue 20, item 8). The study
    must stop with SIGTERM's interrupt (exit 143), trial 2 failed as ``interrupted``, nothing RUNNING.
    """
    storage_cls = optuna.storages.RDBStorage
    create = storage_cls._create_new_trial  # what commits a new trial (Optuna's cached storage calls it)
    calls = []

    def create_then_signal(self, *args, **kwargs):
        trial = create(self, *args, **kwargs)
        calls.append(trial)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)  # delivered at the next bytecode, still inside ask()
        return trial

    monkeypatch.setattr(storage_cls, "_create_new_trial", create_then_signal)
    url = storage_url(None, tmp_path)
    tuner = Tuner("two_link", "ctc_pd", SHORT, plants=1, seed=3, storage=url)
    with Evaluator("serial") as ev, pytest.raises(KeyboardInterrupt) as stopped:
        tuner.optimize(5, ev)
    assert interrupt_status(stopped.value) == ("SIGTERM", 143)
    monkeypatch.undo()
    trials = optuna.load_study(study_name=tuner.study_name, storage=url).trials
    states = {t.number: (t.state.name, t.user_attrs.get("interrupted", False)) for t in trials}
    assert states == {0: ("COMPLETE", False), 1: ("COMPLETE", False), 2: ("FAIL", True)}


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_signal_during_the_save_of_a_finished_run_keeps_it(tmp_path, sig):
    """A signal while a finished ``simulate`` run is saved: the run is saved whole, then the exit says the signal.

    The save is caught in progress (its temporary file is there, the process frozen with SIGSTOP), then
    the signal is sent. The run is complete, so it is completed atomically as run.npz and metrics.json
    (status complete, the full duration); the exit status is 130 / 143 and one line says so. Before, the
    signal raised inside the save and the finished run was discarded (issue 20, item 6).
    """
    from tests.test_faults import FAST, Proc, files, temporaries

    out = tmp_path / "out"
    for duration in ("20", "60"):  # a longer run if the save was too quick to catch
        proc = Proc(["-m", "fnftsm", *FAST, "--duration", duration, "--out", str(out)], tmp_path, f"save{duration}")
        proc.wait_for(lambda: out.is_dir() and any(n.startswith(".run.npz.") for n in temporaries(out)), "save")
        proc.signal_group(signal.SIGSTOP)  # freeze it inside the save, then check that it is inside
        if any(n.startswith(".run.npz.") for n in temporaries(out)) and "run.npz" not in files(out):
            break
        proc.signal_group(signal.SIGCONT)
        proc.finish()
        for name in ("run.npz", "metrics.json"):
            (out / name).unlink(missing_ok=True)
    else:
        pytest.fail("the save was never caught in progress")
    proc.signal_group(sig)
    proc.signal_group(signal.SIGCONT)
    code = proc.finish()
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], proc.stderr
    assert f"interrupted by {sig.name} while saving: the finished run was saved whole" in proc.stderr, proc.stderr
    run = Result.load(out / "run.npz")
    assert run.metadata["status"] == "complete" and float(run.t[-1]) == pytest.approx(float(duration))
    assert json.loads((out / "metrics.json").read_text())["status"] == "complete"
    assert temporaries(out) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_signal_stops_a_serial_study_and_keeps_its_records(tmp_path, sig):
    """SIGINT/SIGTERM during a serial Monte Carlo study: it stops (130/143), the journal keeps the finished records.

    Serially the case running in the driver stops at its current step; the interrupt propagates instead of
    being recorded as a failed case (the study used to go on, or end in CaseFailedError).
    """
    from tests.test_faults import STUDY, Proc, journal_records

    script = STUDY.replace('executor="process",\n                        max_workers=2,', 'executor="serial",')
    script = script.replace("except KeyboardInterrupt:", "except KeyboardInterrupt as exc:")
    script = script.replace(
        "sys.exit(130)", "sys.exit({'SIGTERM': 143}.get(getattr(exc, 'signal_name', str(exc)), 130))"
    )
    assert 'executor="serial"' in script
    journal = tmp_path / "mc.jsonl"
    proc = Proc(["-c", script, str(journal)], tmp_path, "study")
    proc.wait_for(lambda: len(journal_records(journal)) >= 2, "two finished records")
    proc.signal_group(sig)
    code = proc.finish()
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], proc.stderr
    kept = journal_records(journal)
    assert 2 <= len(kept) < 6 and all(r["status"] == "complete" for r in kept)

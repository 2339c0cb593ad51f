"""Signals: one stop request (SIGINT/SIGTERM) read at safe points by simulations, studies and tuning.

A signal is delivered for real (``os.kill`` of this process or of a CLI subprocess) at the moment under
test: inside an Optuna storage call, during a serial tuning case, while a study runs. What is checked is
what stays behind: the exit status (130 / 143), no trial left ``RUNNING``, the finished work kept.
"""

from __future__ import annotations

import os
import signal
import sys
from dataclasses import replace

import pytest

from fnftsm.cli._common import interrupt_status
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

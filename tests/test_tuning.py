"""Tuning studies: infeasible samples, resume after SIGKILL, reproducibility, held-out seeds, CLI, Dask."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from fnftsm.control.registry import Param, get_controller
from fnftsm.errors import ParameterError, StudyMismatchError
from fnftsm.scenarios import get_scenario, load_scenario
from fnftsm.tuning import Evaluator, Tuner, parse_objective, storage_url, tune
from fnftsm.tuning.study import SCORE_FIELDS

optuna = pytest.importorskip("optuna")

#: Short runs keep the tests at seconds: the realistic conditions (noise, ±10 % plants, payload, limits) on 0.25 s.
SHORT = replace(get_scenario("realistic"), name="short", duration=0.25, metric_t0=0.1)


def _env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _short_file(tmp_path: Path, duration: float = 0.25) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(f'base = "realistic"\nname = "short"\nduration = {duration}\nmetric_t0 = 0.1\n')
    return path


def _finished(url: str, name: str) -> list:
    study = optuna.load_study(study_name=name, storage=url)
    return [t for t in study.trials if t.state.name == "COMPLETE" or "infeasible" in t.user_attrs]


def test_infeasible_samples_are_recorded(tmp_path):
    """Samples the controller refuses (dt kd >= 2 fails the sampled-data check) are kept with the reason.

    kd in [1500, 2500] 1/s at dt = 1 ms: about half the samples are infeasible; the study still ends
    with exactly the requested number of finished trials, and the feasible ones are complete.
    """
    space = get_controller("ctc_pd").space.extended(Param("kd", 1500.0, 2500.0))
    tuner = Tuner("two_link", "ctc_pd", SHORT, space=space, plants=1, storage=storage_url(None, tmp_path))
    with Evaluator() as ev:
        study = tuner.optimize(6, ev)
    finished = tuner.finished(study)
    assert len(finished) == 6
    infeasible = [t for t in finished if "infeasible" in t.user_attrs]
    assert infeasible, "no sample was infeasible"
    for t in infeasible:
        assert t.params["kd"] >= 2000.0 and "StabilityError" in t.user_attrs["infeasible"]
    assert all(t.params["kd"] < 2000.0 for t in finished if t.state.name == "COMPLETE")


def test_same_seed_same_trials(tmp_path):
    """Two serial studies with the same seed draw the same parameters and get the same values."""
    runs = []
    for i in range(2):
        tuner = Tuner("two_link", "ctc_pd", SHORT, plants=2, seed=7, storage=storage_url(None, tmp_path / str(i)))
        with Evaluator() as ev:
            study = tuner.optimize(4, ev)
        runs.append([(t.params, t.values) for t in sorted(study.trials, key=lambda t: t.number)])
    assert runs[0] == runs[1]


def test_heldout_seeds_disjoint_and_scores(tmp_path):
    """Held-out cases use seeds that never appear in tuning; best.json has the specified layout."""
    tuner = Tuner("two_link", "bl_smc", SHORT, plants=3, storage=storage_url(None, tmp_path))
    with Evaluator() as ev:
        best, records = tune(tuner, 2, ev, tmp_path, heldout=4, figures=False)
    tuning = {s for pair in tuner.seeds for s in pair}
    held = {(r["case"]["perturbation"]["random"]["seed"], r["case"]["noise"]["seed"]) for r in records["tuned"]}
    assert len(held) == 4 and not ({s for pair in held for s in pair} & tuning)
    study = optuna.load_study(study_name=tuner.study_name, storage=tuner.storage)
    assert set(best) == {"robot", "method", "scenario", "params", "tuning", "heldout"}
    for gains in ("default", "tuned"):
        assert tuple(best["heldout"][gains]) == SCORE_FIELDS and best["heldout"][gains]["n"] == 4
    assert len(study.trials) == 2


def test_study_created_differently_is_refused(tmp_path):
    """A stored study is resumed only with the same identity; another objective is a clear error."""
    url = storage_url(None, tmp_path)
    with Evaluator() as ev:
        Tuner("two_link", "ctc_pd", SHORT, plants=1, storage=url).optimize(1, ev)
    with pytest.raises(StudyMismatchError, match="created with another objective"):
        Tuner("two_link", "ctc_pd", SHORT, plants=1, storage=url, objective="iae").open_study()


def test_study_of_an_older_version_resumes(tmp_path):
    """A study stored before the scenario gained fields (``path``, ``frame``) resumes; another value is refused."""
    url = storage_url(None, tmp_path)
    tuner = Tuner("two_link", "ctc_pd", SHORT, plants=1, storage=url)
    study = tuner.open_study()
    old = dict(study.user_attrs["fnftsm"])
    old["scenario"] = {k: v for k, v in old["scenario"].items() if k not in ("path", "frame")}
    study.set_user_attr("fnftsm", old)
    tuner.open_study()  # the fields it lacks were unset when it was made: the same study
    old["scenario"]["duration"] = 99.0
    study.set_user_attr("fnftsm", old)
    with pytest.raises(StudyMismatchError, match="created with another scenario"):
        tuner.open_study()


def test_bad_input_is_named():
    """Unknown objectives and scenarios list the valid ones; bad storage URLs are clear errors."""
    with pytest.raises(ParameterError, match="objective 'rsme' is unknown; valid objectives: rmse, iae"):
        parse_objective("rsme")
    assert parse_objective("rmse,chattering").multi and parse_objective("rmse=1,chattering=1e-6").n_values == 1
    with pytest.raises(ParameterError, match="scenario 'realism' is unknown; built-in scenarios: paper, realistic"):
        get_scenario("realism")
    with pytest.raises(ParameterError, match="scenario 'paper' applies to two_link only"):
        Tuner("ur5", "method1", "paper", storage="sqlite://")
    from fnftsm.errors import StudyStorageError

    with pytest.raises(StudyStorageError, match="cannot open study storage"):
        Tuner("two_link", "ctc_pd", SHORT, storage="nosuchdialect://x").open_study()


def test_scenario_file_toml(tmp_path):
    """A TOML scenario file starts from a built-in one and overrides fields; unknown keys are named."""
    s = load_scenario(_short_file(tmp_path))
    assert (s.name, s.duration, s.payload, s.noise_q) == ("short", 0.25, 1.0, 1e-4)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"base": "paper", "payload_kg": 1}))
    with pytest.raises(ParameterError, match=r"unknown scenario field\(s\) payload_kg"):
        load_scenario(bad)


@pytest.mark.slow
def test_resume_after_sigkill(tmp_path):
    """A tune killed with SIGKILL after a few trials and rerun ends with exactly N finished trials.

    The trials finished before the kill are unchanged (same parameters, same values).
    """
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fnftsm", "tune", "--robot", "two_link", "--method", "ctc_pd", "--trials", "12"]
    cmd += ["--plants", "2", "--heldout", "1", "--scenario", str(_short_file(tmp_path, 1.5)), "--out", str(out)]
    cmd += ["--no-progress"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    url, name = storage_url(None, out), "two_link-ctc_pd-short"
    deadline = time.monotonic() + 240
    before: list = []
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        try:
            before = _finished(url, name)
        except Exception:  # the study does not exist yet
            continue
        if len(before) >= 3:
            break
    assert proc.poll() is None, "the study finished before it could be killed: " + proc.stderr.read().decode()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _finished(url, name)
    assert 3 <= len(before) < 12
    rerun = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    after = _finished(url, name)
    assert len(after) == 12
    old = {t.number: (t.params, t.values) for t in before}
    assert {t.number: (t.params, t.values) for t in after if t.number in old} == old
    with open(out / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert sum(r["state"] in {"complete", "infeasible"} for r in rows) == 12


class _InterruptedAt(Tuner):
    """A tuner whose ``cases`` raise KeyboardInterrupt on call ``at``: Ctrl-C after a trial is asked, before it runs."""

    def __init__(self, *args, at: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls, self.at = 0, at

    def cases(self, params, seeds):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return super().cases(params, seeds)


def test_interrupt_between_ask_and_submit_leaves_no_running_trial(tmp_path):
    """Ctrl-C after Optuna handed out a trial but before its cases were submitted fails that trial (`interrupted`).

    Nothing stays RUNNING (which only a rerun on this host would have repaired), and the resumed study
    still ends with exactly N finished trials.
    """
    url = storage_url(None, tmp_path)
    with Evaluator("serial") as ev:
        with pytest.raises(KeyboardInterrupt):
            _InterruptedAt("two_link", "ctc_pd", SHORT, plants=1, seed=3, storage=url, at=3).optimize(5, ev)
        tuner = Tuner("two_link", "ctc_pd", SHORT, plants=1, seed=3, storage=url)
        states = {t.number: (t.state.name, t.user_attrs.get("interrupted", False)) for t in tuner.open_study().trials}
        assert states == {0: ("COMPLETE", False), 1: ("COMPLETE", False), 2: ("FAIL", True)}
        study = tuner.optimize(5, ev)
    assert len(tuner.finished(study)) == 5 and not any(t.state.name == "RUNNING" for t in study.trials)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("executor", "sig"),
    [("process", signal.SIGINT), ("process", signal.SIGTERM), ("serial", signal.SIGINT), ("serial", signal.SIGTERM)],
    ids=lambda x: getattr(x, "name", x),
)
def test_signal_to_a_pool_tune_exits_with_its_status_and_no_worker(tmp_path, executor, sig):
    """SIGINT to the process group (Ctrl-C) or SIGTERM to the driver alone, during a 2-worker or a serial tune.

    The driver exits 130 / 143 with one line naming the signal; its workers, which leave Ctrl-C to the
    driver, are gone with it (killed, not awaited); no trial stays RUNNING. Serially the case running in
    the driver stops at its current step (it was recorded as a lost worker and the study went on).
    """
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fnftsm", "tune", "--robot", "two_link", "--method", "ctc_pd", "--trials", "40"]
    cmd += ["--plants", "2", "--heldout", "1", "--scenario", str(_short_file(tmp_path, 3.0)), "--out", str(out)]
    cmd += ["--executor", executor, *(["--workers", "2"] if executor == "process" else []), "--no-progress"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    url, name = storage_url(None, out), "two_link-ctc_pd-short"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        try:
            if len(_finished(url, name)) >= 2:
                break
        except Exception:  # the study does not exist yet
            continue
    assert proc.poll() is None, "the study finished before the signal: " + proc.stderr.read().decode()
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    try:
        code = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    stderr = proc.stderr.read().decode()
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], stderr
    assert f"interrupted by {sig.name}: finished trials are stored" in stderr and "Traceback" not in stderr, stderr
    time.sleep(0.5)  # the workers' SIGKILL is delivered; they are reaped by init
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)
    trials = optuna.load_study(study_name=name, storage=url).trials
    assert trials and not any(t.state.name == "RUNNING" for t in trials)


@pytest.mark.slow
def test_cli_tune_simulate_compare_end_to_end(tmp_path):
    """`tune`, `simulate --params best.json` and `compare` on two_link with a tiny budget write their files."""
    scen = str(_short_file(tmp_path))
    tune_out = tmp_path / "tune"
    base = [sys.executable, "-m", "fnftsm"]
    proc = subprocess.run(
        [
            *base,
            *"tune --robot two_link --method method1 --trials 3 --plants 1 --heldout 2 --scenario".split(),
            scen,
            *"--objective rmse,chattering --out".split(),
            str(tune_out),
        ],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    best = json.loads((tune_out / "best.json").read_text())
    assert (best["robot"], best["method"], best["scenario"]) == ("two_link", "method1", "short")
    assert {"p", "q", "a", "alpha"} <= set(best["params"]) and set(best["heldout"]) == {"default", "tuned"}
    assert {"history.png", "pareto.png", "trials.csv", "report.html"} <= {p.name for p in tune_out.iterdir()}
    assert "report.html not written" not in proc.stderr  # the report reads the trials.csv that tune writes
    page = (tune_out / "report.html").read_text()
    assert "rmse" in page and "chattering" in page and "Trials" in page
    sim_out = tmp_path / "sim"
    proc = subprocess.run(
        [
            *base,
            *"simulate --robot two_link --method method1 --duration 0.3 --params".split(),
            str(tune_out / "best.json"),
            "--out",
            str(sim_out),
        ],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode in (0, 3), proc.stderr
    run = json.loads((sim_out / "metrics.json").read_text())
    assert run["controller"] == "method1"
    from fnftsm.result import Result

    saved = Result.load(sim_out / "run.npz").metadata["controller_params"]
    assert saved["a"] == [pytest.approx(best["params"]["a"])] * 2  # the tuned gain reached the controller
    cmp_out = tmp_path / "cmp"
    proc = subprocess.run(
        [
            *base,
            *"compare --robots two_link --methods method1,ctc --trials 2 --plants 1 --heldout 2".split(),
            *"--executor process --workers 2 --scenario".split(),
            scen,
            "--out",
            str(cmp_out),
        ],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    table = json.loads((cmp_out / "compare.json").read_text())
    assert (table["scenario"], table["trials"]) == ("short", 2)
    n_budgets = len(table["budgets"]["two_link"])
    assert [(r["method"], r["gains"]) for r in table["rows"]] == [
        (m, g) for m in ("method1", "ctc_pd") for g in ("default", *["tuned"] * n_budgets)
    ]
    assert all(set(SCORE_FIELDS) | {"robot", "method", "gains", "budget", "verdict"} <= set(r) for r in table["rows"])
    assert "## two_link" in (cmp_out / "compare.md").read_text()
    assert (cmp_out / "two_link_fronts.png").stat().st_size > 1000
    assert "<html" in (cmp_out / "two_link_median_runs.html").read_text().lower()
    assert (cmp_out / "report.html").exists() and "report.html not written" not in proc.stderr


def test_cli_refuses_zero_trials(tmp_path):
    """`--trials 0` is refused by the parser with a message."""
    proc = subprocess.run(
        [sys.executable, *"-m fnftsm tune --robot two_link --method method1 --trials 0 --out".split(), str(tmp_path)],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "must be a positive integer" in proc.stderr


@pytest.mark.slow
def test_study_on_dask_cluster_by_address(tmp_path):
    """A study runs its trials on a real Dask LocalCluster reached by its scheduler address."""
    distributed = pytest.importorskip("distributed")
    import logging

    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
    ) as cluster:
        tuner = Tuner("two_link", "ctc_pd", SHORT, plants=2, storage=storage_url(None, tmp_path))
        with Evaluator(scheduler=cluster.scheduler_address) as ev:
            assert ev.description == f"dask({cluster.scheduler_address})"
            study = tuner.optimize(2, ev)
        with distributed.Client(cluster.scheduler_address) as client:  # the user's cluster outlives the study
            assert len(client.scheduler_info()["workers"]) == 1
    assert len(tuner.finished(study)) == 2
    pids = {w.rsplit(":", 1)[1] for t in study.trials for w in t.user_attrs["workers"]}
    assert pids and str(os.getpid()) not in pids  # the cases ran in the cluster's worker process


def test_diverged_case_counts_as_penalty(tmp_path):
    """A diverging case gives the objective's stated penalty and is recorded with its time and check.

    Method 1 with the full-memory Grünwald–Letnikov operator and the stability override diverges
    within milliseconds at 1 kHz without torque limits (docs/theory.md); the study goes on and every
    trial is complete.
    """
    from fnftsm.tuning import OBJECTIVES

    paper = replace(get_scenario("paper"), duration=1.0, metric_t0=0.5)
    fixed = {"scheme": "gl", "allow_unstable": True}
    space = get_controller("method1").space.narrowed(alpha=0.1, a=(50.0, 300.0))  # per-step factor a h^0.1 > 2
    tuner = Tuner("two_link", "method1", paper, space=space, fixed=fixed, storage=storage_url(None, tmp_path))
    with Evaluator() as ev:
        study = tuner.optimize(2, ev)
    for t in study.trials:
        assert t.state.name == "COMPLETE" and t.values == [OBJECTIVES["rmse"].penalty]
        assert len(t.user_attrs["diverged"]) == 1  # one case: the paper scenario has no random plant
        for d in t.user_attrs["diverged"]:
            assert 0.0 < d["time_s"] < paper.duration and d["reason"]


def _running_at_once(intervals: list[tuple[float, float]]) -> int:
    """The largest number of the intervals that contain a common moment."""
    events = sorted([(a, 1) for a, _ in intervals] + [(b, -1) for _, b in intervals], key=lambda e: (e[0], e[1]))
    now = most = 0
    for _, step in events:
        now += step
        most = max(most, now)
    return most


@pytest.mark.slow
def test_process_pool_keeps_trials_in_flight(tmp_path):
    """On a pool of 2 workers the trials overlap, across what would be batch boundaries, and stay reproducible.

    The Optuna storage shows window = 3 trials running at once (asked before the oldest is told). The
    workers' recorded case intervals show cases of two trials running at the same moment on two
    processes, among them trials i and j with i // 2 != j // 2, which a driver running 2 trials at a
    time and waiting for both would never overlap. A second study of the same seed on the same window
    draws the same trials, although its cases finish in another order (the first 5 trials are the
    default gains and random start-up draws; the later ones are TPE's, fitted to what was told).
    """
    # Cases long enough (about 0.2 s of work each) that the workers, not the driver's Optuna writes
    # (about 0.1 s of CPU per trial), set the pace: with 1 s cases the workers sat idle between
    # submissions on a loaded machine and rarely ran at the same moment at all.
    scenario = replace(SHORT, duration=4.0, metric_t0=0.5)
    runs = []
    with Evaluator("process", workers=2) as ev:
        assert ev.window == 3
        for i in range(2):
            tuner = Tuner(
                "two_link", "ctc_pd", scenario, plants=1, seed=5, storage=storage_url(None, tmp_path / str(i))
            )
            study = tuner.optimize(9, ev)
            trials = sorted(study.trials, key=lambda t: t.number)
            assert len(tuner.finished(study)) == 9 and all(t.state.name == "COMPLETE" for t in trials)
            runs.append([(t.params, t.values) for t in trials])
            told = [(t.datetime_start.timestamp(), t.datetime_complete.timestamp()) for t in trials]
            assert _running_at_once(told) == ev.window
            cases = [(t.number, run) for t in trials for run in t.user_attrs["case_runs"]]
            overlapping = {
                (i, j)
                for i, a in cases
                for j, b in cases
                if i < j
                and a["worker"] != b["worker"]
                and a["start_unix_s"] < b["end_unix_s"]
                and b["start_unix_s"] < a["end_unix_s"]
            }
            assert any(i // 2 != j // 2 for i, j in overlapping), overlapping
    assert runs[0] == runs[1]


@pytest.mark.slow
def test_lost_worker_is_replaced(tmp_path):
    """A pool worker killed with SIGKILL, while cases run or between batches: a new pool runs them, all complete."""
    scenario = replace(SHORT, duration=1.0, metric_t0=0.5)
    cases = scenario.cases("two_link", "ctc_pd", {}, [(1, 2), (3, 4), (5, 6), (7, 8)])
    with Evaluator("process", workers=2) as ev:
        old = {r["worker"]["pid"] for r in ev.run(cases[:2])}
        batch = ev.submit(cases)
        os.kill(next(iter(old)), signal.SIGKILL)  # while the cases run
        records = ev.gather(batch)
        assert [r["status"] for r in records] == ["complete"] * 4
        new = {r["worker"]["pid"] for r in records} - old
        assert new  # some ran on the new pool's workers
        os.kill(next(iter(new)), signal.SIGKILL)  # between batches: the next submit finds the pool broken
        time.sleep(1.0)
        records = ev.run(cases[:2])
        assert [r["status"] for r in records] == ["complete"] * 2 and not {r["worker"]["pid"] for r in records} & new


def test_interrupted_default_trial_is_run_again(tmp_path):
    """A study whose default-gains trial was interrupted runs them again, so 'chattering<=default' resolves."""
    from fnftsm.dynamics import load_robot
    from fnftsm.tuning.study import default_point

    url = storage_url(None, tmp_path)
    tuner = Tuner("two_link", "ctc_pd", SHORT, plants=1, storage=url, constraints=("chattering<=default",))
    study = tuner.open_study()
    point = default_point(tuner.spec, tuner.space, tuner.spec.defaults(load_robot("two_link"), SHORT.dt))
    study.enqueue_trial(point, user_attrs={"default_gains": True})
    trial = study.ask()  # the default gains; then the driver is interrupted before telling them
    trial.set_user_attr("interrupted", True)
    study.tell(trial, state=optuna.trial.TrialState.FAIL)
    with Evaluator() as ev:
        study = tuner.optimize(3, ev)
    defaults = [t for t in study.trials if t.user_attrs.get("default_gains") and t.state.name == "COMPLETE"]
    assert len(defaults) == 1 and defaults[0].params == point and len(tuner.finished(study)) == 3


def test_studies_and_tuning_go_through_one_executor(tmp_path, monkeypatch):
    """A study (``execute``) and a tuning study submit their cases to the same class, on a process pool too.

    ``fnftsm.tuning.Evaluator`` is ``fnftsm.studies.executor.Evaluator``; every submit is recorded with the
    class and kind of the executor that made it: both callers reach it, serially and on a pool of 2.
    """
    from fnftsm.studies import execute, executor

    assert Evaluator is executor.Evaluator
    seen: list[tuple[str, type, str]] = []
    submit = executor.Evaluator.submit

    def recorded(self, cases, keep_results=False):  # type: ignore[no-untyped-def]
        seen.append((caller, type(self), self.kind))
        return submit(self, cases, keep_results)

    monkeypatch.setattr(executor.Evaluator, "submit", recorded)
    cases = SHORT.cases("two_link", "ctc_pd", {}, [(1, 2), (3, 4)])
    caller = "study"
    for kind in ("serial", "process"):
        records, _ = execute(cases, executor=kind, max_workers=None if kind == "serial" else 2)
        assert [r["status"] for r in records] == ["complete"] * 2 and all("ran_unix_s" in r for r in records)
    caller = "tuning"
    for kind in ("serial", "process"):
        tuner = Tuner("two_link", "ctc_pd", SHORT, plants=1, storage=storage_url(None, tmp_path / kind))
        with Evaluator(kind, workers=None if kind == "serial" else 2) as ev:
            assert len(tuner.finished(tuner.optimize(1, ev))) == 1
    assert {(c, k) for c, _, k in seen} == {(c, k) for c in ("study", "tuning") for k in ("serial", "process")}
    assert {cls for _, cls, _ in seen} == {executor.Evaluator}

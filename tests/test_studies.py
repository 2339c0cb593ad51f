"""Studies: declarative cases, Monte Carlo, sweeps, and the serial / process / Dask executors."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from fnftsm import metrics
from fnftsm.dynamics import RandomPerturbation
from fnftsm.errors import ParameterError
from fnftsm.paper import paper_case, run_paper_case
from fnftsm.studies import (
    Case,
    CaseFailedError,
    StudyResult,
    aggregate,
    execute,
    monte_carlo,
    run_batch,
    run_case,
    sample_seeds,
    sweep,
)

# The runs are deterministic (fixed-step RK4, seeded perturbations): the same case gives the same
# floating-point operations in any process, so records agree to round-off at most.
SAME_RUN_RTOL = 1e-12

BOUNDS = RandomPerturbation(mass=0.1, inertia=0.1, com=0.01)  # ±10 %, ±10 %, ±1 cm [m]


@pytest.fixture(scope="module")
def tiny() -> Case:
    """The paper case, method 1, 0.3 s at 1 kHz; metrics window from 0.1 s."""
    return paper_case("method1", mode="sampled", duration=0.3, metric_t0=0.1)


def _metric_arrays(records: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    keys = [k for k, v in records[0]["metrics"].items() if isinstance(v, list)]
    return {k: np.array([[np.nan if x is None else x for x in r["metrics"][k]] for r in records]) for k in keys}


def _assert_same_metrics(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert [r["index"] for r in a] == [r["index"] for r in b]
    assert [r["status"] for r in a] == [r["status"] for r in b]
    assert [r["case"] for r in a] == [r["case"] for r in b]
    xa, xb = _metric_arrays(a), _metric_arrays(b)
    assert xa.keys() == xb.keys()
    for k in xa:
        np.testing.assert_allclose(xb[k], xa[k], rtol=SAME_RUN_RTOL, atol=0, equal_nan=True, err_msg=k)


def test_run_case_record_matches_the_paper_run(tiny: Case) -> None:
    """run_case returns a JSON-friendly record whose metrics are those of the same run made directly."""
    rec = run_case(tiny)
    assert rec["status"] == "complete" and rec["divergence"] is None
    assert rec["case"] == tiny.to_dict() and rec["label"] == "method1"
    assert rec["n_samples"] == 301 and rec["plant_perturbation"] == [] and rec["warnings"] == []
    assert rec["wall_time_s"] > 0 and "result" not in rec
    json.dumps(rec, allow_nan=False)  # strict JSON
    direct = metrics.summary(run_paper_case("method1", mode="sampled", duration=0.3), t0=0.1)
    assert rec["metrics"] == direct
    kept = run_case(tiny, keep_result=True)["result"]
    np.testing.assert_array_equal(kept.e, run_paper_case("method1", mode="sampled", duration=0.3).e)


def test_run_case_divergence_is_a_record(tiny: Case) -> None:
    """A run that diverges (GL operator past its stability limit) is a 'diverged' record with the time."""
    case = tiny.with_params(scheme="gl", allow_unstable=True)
    rec = run_case(case, keep_result=True)
    assert rec["status"] == "diverged" and rec["metrics"] is None
    assert rec["divergence"]["time_s"] == pytest.approx(0.002)  # two control periods (measured: |v| > 1e3 rad/s)
    assert "max_speed" in rec["divergence"]["check"]
    assert any("StabilityOverrideWarning" in w for w in rec["warnings"])
    assert rec["result"].t[-1] == pytest.approx(rec["divergence"]["time_s"])
    agg = aggregate([rec, run_case(tiny)])
    assert agg["n_diverged"] == 1 and agg["fraction_diverged"] == 0.5 and agg["n_complete"] == 1


def test_case_is_declarative(tiny: Case) -> None:
    """A Case survives pickle and a JSON round trip, and rejects unknown names and inconsistent modes."""
    case = replace(tiny, perturbation={"random": RandomPerturbation(0.1, 0.1, 0.01, seed=3)}, params={"c": 20.0})
    assert pickle.loads(pickle.dumps(case)) == case
    assert Case.from_dict(json.loads(json.dumps(case.to_dict()))) == case
    with pytest.raises(ParameterError, match=r"valid options: .*substeps"):
        replace(tiny, options={"substep": 2})
    with pytest.raises(ParameterError, match="dt=None"):
        replace(tiny, mode="continuous")
    with pytest.raises(ParameterError, match="valid controllers: method1"):
        replace(tiny, controller="method4")
    with pytest.raises(ParameterError, match="metric_t0"):
        replace(tiny, metric_t0=2.0)


def test_monte_carlo_is_reproducible_and_samples_differ(tiny: Case) -> None:
    """The same seed gives the same study; the samples' drawn perturbations differ and respect the bounds."""
    a = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=7)
    b = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=7)
    assert a.kind == "monte_carlo" and len(a.records) == 4
    assert [r["metrics"] for r in a.records] == [r["metrics"] for r in b.records]
    drawn = np.array(
        [[d["mass_factor"] for d in r["plant_perturbation"][0]["random_drawn"]] for r in a.records]
    )  # (sample, body)
    assert len({tuple(row) for row in drawn}) == 4
    assert np.all(np.abs(drawn - 1.0) <= BOUNDS.mass)
    rmse = a.values("rmse_after_0.1s_rad")
    assert len({tuple(row) for row in rmse}) == 4  # different plants, different errors
    c = monte_carlo(tiny, 2, perturbation=BOUNDS, seed=8)
    assert c.records[0]["varied"]["perturbation_seed"] != a.records[0]["varied"]["perturbation_seed"]
    assert sample_seeds(7, 2) == sample_seeds(7, 4)[:2]  # a larger n extends a study


def test_aggregate_matches_numpy(tiny: Case) -> None:
    """Aggregate mean, std (ddof 1), min, percentiles and max equal numpy's on the records."""
    study = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=1)
    agg = study.aggregate
    assert agg["n_runs"] == 4 and agg["n_complete"] == 4 and agg["fraction_diverged"] == 0.0
    for key in ("rmse_after_0.1s_rad", "torque_rms_Nm", "chattering_Nm_per_s"):
        x = np.array([r["metrics"][key] for r in study.records], dtype=float)
        entry = agg["metrics"][key]
        np.testing.assert_allclose(entry["mean"], x.mean(axis=0), rtol=1e-14)
        np.testing.assert_allclose(entry["std"], x.std(axis=0, ddof=1), rtol=1e-12)
        np.testing.assert_allclose(entry["min"], x.min(axis=0), rtol=0)
        np.testing.assert_allclose(entry["max"], x.max(axis=0), rtol=0)
        for p in (5, 50, 95):
            np.testing.assert_allclose(entry[f"p{p}"], np.percentile(x, p, axis=0), rtol=1e-14)
        assert entry["n"] == [4, 4]
    # first reach is never within 0.3 s: no values, None statistics
    assert agg["metrics"]["first_reach_s"]["n"] == [0, 0] and agg["metrics"]["first_reach_s"]["mean"] == [None, None]


def test_study_result_json_and_table(tiny: Case, tmp_path: Any) -> None:
    """A study round-trips through strict JSON, rebuilds its cases, and renders a markdown table."""
    study = monte_carlo(tiny, 2, perturbation=BOUNDS, seed=1)
    back = StudyResult.from_json(study.to_json(tmp_path / "mc.json"))
    assert back.records == json.loads(json.dumps(study.records)) and back.aggregate == study.aggregate
    assert [c.perturbation["random"].seed for c in back.cases()] == [s for s, _ in sample_seeds(1, 2)]
    table = study.table()
    assert table.startswith("| metric | joint | mean | std |") and "| rmse_after_0.1s_rad | 2 |" in table
    assert "2 runs: 2 complete, 0 diverged" in table


def test_sweep_grid(tiny: Case) -> None:
    """A 2x2 sweep gives 4 records in product order, each with its parameters applied."""
    study = sweep(tiny, {"a": [30.0, 60.0], "c": [20.0, 50.0]})
    assert study.kind == "sweep" and len(study.records) == 4
    points = [{"a": 30.0, "c": 20.0}, {"a": 30.0, "c": 50.0}, {"a": 60.0, "c": 20.0}, {"a": 60.0, "c": 50.0}]
    assert [r["varied"] for r in study.records] == points
    assert [r["case"]["params"] for r in study.records] == points
    obs = study.values("observer_rmse_Nm")
    assert len({tuple(row) for row in obs}) == 4  # every parameter reaches the controller
    assert study.table().splitlines()[0].startswith("| a | c | status |")


def test_sweep_bad_input_fails_before_dispatch(tiny: Case, monkeypatch: pytest.MonkeyPatch) -> None:
    """An unknown name (valid ones listed) or a rejected value fails before any case is run."""
    import fnftsm.studies.designs as designs

    def no_dispatch(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("work was dispatched")

    monkeypatch.setattr(designs, "execute", no_dispatch)
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) 'gain' for controller 'method1'; valid .*k1"):
        sweep(tiny, {"a": [30.0], "gain": [1.0]})
    with pytest.raises(ParameterError, match="alpha"):
        sweep(tiny, {"alpha": [0.1, 1.5]})  # 0 < alpha < 1
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) .k3. for controller .method3."):
        sweep(replace(tiny, controller="method3"), {"k3": [1.0]})
    with pytest.raises(ParameterError, match="non-empty list"):
        sweep(tiny, {"a": []})


def test_worker_exception_names_the_case(tiny: Case) -> None:
    """An exception other than divergence stops the batch with the case; on_error='record' goes on."""
    bad = replace(tiny, reference={"type": "ConstantReference", "q": [0.0, 0.0, 0.0]}, label="bad")
    with pytest.raises(CaseFailedError, match=r"case 1 \(bad\) raised ParameterError: reference") as info:
        execute([tiny, bad])
    assert info.value.case == bad and info.value.index == 1 and len(info.value.records) == 1
    records, _ = execute([bad, tiny], on_error="record")
    assert [r["status"] for r in records] == ["error", "complete"]
    assert run_batch([tiny]).aggregate["n_complete"] == 1
    with pytest.raises(ParameterError, match="reference"):
        run_batch([tiny, bad])  # run_batch checks every case before dispatching


def test_executor_arguments_are_checked(tiny: Case) -> None:
    """Unknown executors and a worker count for the serial executor are errors."""
    with pytest.raises(ParameterError, match="'serial', 'process', 'dask'"):
        execute([tiny], executor="threads")
    with pytest.raises(ParameterError, match="max_workers"):
        execute([tiny], executor="serial", max_workers=2)


def test_process_pool_matches_serial(tiny: Case) -> None:
    """The same Monte Carlo on two worker processes gives the serial records (runs are deterministic)."""
    serial = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=5)
    pooled = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=5, executor="process", max_workers=2)
    assert pooled.executor == "process(2 workers)"
    _assert_same_metrics(serial.records, pooled.records)


def test_study_replaces_a_lost_pool_worker(tiny: Case) -> None:
    """A pool worker killed during a study (SIGKILL after the first record): a new pool runs the cases in flight.

    The study's lost-worker policy is tuning's (one executor): every case completes, some on the new
    pool's workers, and no case is recorded as an error.
    """
    import os
    import signal

    killed: list[int] = []

    def kill_first_worker(record: dict[str, Any]) -> None:
        if not killed:
            killed.append(record["worker"]["pid"])
            os.kill(killed[0], signal.SIGKILL)

    cases = [replace(tiny, label=f"c{i}") for i in range(8)]
    records, description = execute(cases, executor="process", max_workers=2, on_record=kill_first_worker)
    assert description == "process(2 workers)" and killed
    assert [r["status"] for r in records] == ["complete"] * 8 and [r["index"] for r in records] == list(range(8))
    assert len({r["worker"]["pid"] for r in records}) > 2  # the new pool's workers ran the cases in flight


def test_pool_worker_dies_on_sigterm_under_a_stop_request(tiny: Case) -> None:
    """A pool worker forked while the driver's stop request is installed still dies on SIGTERM.

    The pool terminates its workers with SIGTERM when one died, then waits for them: a worker that
    kept the handler copied by the fork survived it, and the study hung. The case it ran is run once
    more on a new pool (or had finished).
    """
    import os
    import signal
    import time

    from fnftsm._interrupts import STOP
    from fnftsm.studies import Evaluator

    with STOP, Evaluator("process", workers=1) as ev:
        pid = ev.run([tiny])[0]["worker"]["pid"]
        batch = ev.submit([replace(tiny, duration=3.0)])
        time.sleep(1.0)  # the worker runs the case
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + 10.0
        while os.path.exists(f"/proc/{pid}") and open(f"/proc/{pid}/stat").read().split()[2] != "Z":
            assert time.monotonic() < deadline, "the pool worker survived SIGTERM"
            time.sleep(0.05)
        record = ev.gather(batch)[0]
    assert record["status"] == "complete"


@pytest.mark.slow
def test_dask_matches_serial(tiny: Case) -> None:
    """A real Dask LocalCluster (2 worker processes), owned or given as a Client, gives the serial records."""
    from distributed import Client, LocalCluster

    serial = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=5)
    owned = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=5, executor="dask", max_workers=2)
    assert owned.executor == "dask(2 workers)"
    _assert_same_metrics(serial.records, owned.records)
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        given = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=5, executor=client)
        assert given.executor.startswith("dask(tcp://")
        assert len({r["worker"]["pid"] for r in given.records}) == 2  # both workers ran cases
        assert client.submit(sum, [1, 2]).result() == 3  # a given client is left open
    _assert_same_metrics(serial.records, given.records)


def test_import_does_not_import_dask() -> None:
    """Importing fnftsm, and fnftsm.studies, loads neither dask nor distributed."""
    code = (
        "import sys, fnftsm, fnftsm.studies; "
        "bad = [m for m in ('dask', 'distributed') if m in sys.modules]; "
        "sys.exit(f'imported {bad}' if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_journal_resumes_without_recomputing_and_refuses_another_study(tiny: Case, tmp_path: Any) -> None:
    """A study journal resumes without recomputing, drops a cut last line, and refuses another study.

    Run again, the study reads its finished cases back; a cut last line (a kill mid-append) is dropped and
    that case runs again; a journal of other cases is refused.
    """
    from fnftsm.errors import StudyFileError
    from fnftsm.studies import StudyJournal

    journal = tmp_path / "mc.jsonl"
    first = monte_carlo(tiny, 3, perturbation=BOUNDS, seed=5, journal=journal)
    lines = journal.read_text().split("\n")
    assert len(lines) == 1 + 3 + 1 and lines[-1] == ""  # header, three records, final newline
    again = monte_carlo(tiny, 3, perturbation=BOUNDS, seed=5, journal=journal)
    assert "3 case(s) resumed" in again.executor
    assert [r["wall_time_s"] for r in again.records] == [r["wall_time_s"] for r in first.records]
    _assert_same_metrics(first.records, again.records)
    # a kill while appending the last record leaves it cut: it is dropped and that case alone runs again
    journal.write_text("\n".join(lines[:3]) + "\n" + lines[3][: len(lines[3]) // 2])
    third = monte_carlo(tiny, 3, perturbation=BOUNDS, seed=5, journal=journal)
    assert "2 case(s) resumed" in third.executor
    _assert_same_metrics(first.records, third.records)
    header, records = StudyJournal.read(journal)
    assert header["kind"] == "monte_carlo" and sorted(records) == [0, 1, 2]
    # a larger n extends the study (the first samples' seeds do not change)
    grown = monte_carlo(tiny, 4, perturbation=BOUNDS, seed=5, journal=journal)
    assert "3 case(s) resumed" in grown.executor and len(grown.records) == 4
    with pytest.raises(StudyFileError, match="belongs to another study"):
        monte_carlo(tiny, 3, perturbation=BOUNDS, seed=6, journal=journal)
    assert StudyResult.from_journal(journal).records[0]["index"] == 0
    (tmp_path / "junk.jsonl").write_text("not json\n")
    with pytest.raises(StudyFileError, match="not a study journal"):
        StudyResult.from_journal(tmp_path / "junk.jsonl")


def test_process_pool_workers_inherit_the_loaded_kernels():
    """Before a fork pool starts, the parent loads the compiled step, so that no worker loads it again.

    Checked in a fresh interpreter: after `warm_compiled_code` the kernels have their compiled
    signature in the parent (a forked worker inherits it); a continuous-only batch loads nothing.
    """
    code = (
        "import sys\n"
        "from fnftsm.paper import paper_case\n"
        "from fnftsm.studies.executor import warm_compiled_code\n"
        "warm_compiled_code([(0, paper_case('method1', duration=0.5, mode='continuous', dt=None, metric_t0=0.1))])\n"
        "print('numba' in sys.modules)\n"
        "warm_compiled_code([(0, paper_case('method1', mode='sampled', duration=0.5, metric_t0=0.1))])\n"
        "from fnftsm.control import _kernels\n"
        "print(len(_kernels.control_step.signatures) > 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "True"]

"""The fair comparison (fnftsm.tuning.comparison): budgets, paired verdicts, fronts, bad input, resume, Dask."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import optuna
import pytest

from fnftsm.cli import main
from fnftsm.control.registry import get_controller
from fnftsm.errors import ParameterError
from fnftsm.scenarios import get_scenario
from fnftsm.tuning import Evaluator, Tuner, storage_url
from fnftsm.tuning.budgets import HELDOUT_TOLERANCE
from fnftsm.tuning.comparison import compare
from fnftsm.tuning.statistics import VERDICTS

#: The realistic conditions (noise, +-10 % plants, payload, URDF limits) on 0.3 s runs: seconds per test.
SHORT = replace(get_scenario("realistic"), name="short", duration=0.3, metric_t0=0.1)


def _env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_rows_cells_fronts_and_budgets_held(tmp_path):
    """Every method at every auto budget: ranks, verdicts, intervals, fronts; each tuned row holds its budget.

    The budget holds on held-out data within the stated tolerance (HELDOUT_TOLERANCE) for every tuned row.
    """
    with Evaluator() as ev:
        table = compare(["two_link"], ["bl_smc", "ctc_pd"], 4, tmp_path, ev, scenario=SHORT, plants=2, heldout=4,
                        replays=False)  # fmt: skip
    budgets = table["budgets"]["two_link"]
    assert 1 <= len(budgets) <= 3 and budgets == sorted(budgets)
    rows = table["rows"]
    assert [(r["method"], r["budget"] and r["budget"]["value"]) for r in rows] == [
        (m, b) for m in ("bl_smc", "ctc_pd") for b in (None, *budgets)
    ]
    for r in rows:
        assert (r["gains"] == "default") == (r["budget"] is None)
        if not r["feasible"]:
            assert r["reason"].startswith("no feasible trial at chattering <= ")
            continue
        assert len(r["cases"]) == 4 and r["verdict"] in VERDICTS and r["rank"] in (1, 2)
        lo, hi = r["ci95_ratio_to_best"]
        assert lo <= hi and (r["rank"] != 1 or (lo, hi) == (1.0, 1.0))
        assert (r["p_value"] is None) == (r["rank"] == 1)
        if r["budget"] is not None:
            assert r["tuning"]["chattering"] <= r["budget"]["value"]  # within budget on the tuning plants
            assert r["metric_median"] <= r["budget"]["value"] * (1 + HELDOUT_TOLERANCE), r  # and held out
            assert r["budget_held"] is True
    cells = table["cells"]
    assert [c["budget"] and c["budget"]["value"] for c in cells] == [None, *budgets]
    for c in cells:
        assert c["summary"] == "no feasible trial" or c["summary"].endswith(" best") or c["summary"].startswith("tied:")
    fr = table["fronts"]["two_link"]
    assert set(fr["methods"]) == {"bl_smc", "ctc_pd"} and all(v["hypervolume"] >= 0 for v in fr["methods"].values())
    assert set(fr["reference"]) == {"rmse", "chattering"}
    md = (tmp_path / "compare.md").read_text()
    assert "## two_link" in md and "| default gains |" in md and f"chattering <= {budgets[0]:.3g}" in md
    assert (tmp_path / "two_link_fronts.png").stat().st_size > 1000
    assert json.loads((tmp_path / "compare.json").read_text())["rows"] == json.loads(json.dumps(rows))


def test_unreachable_budget_is_reported_per_cell(tmp_path):
    """A budget below what any sample reaches gives 'no feasible trial at chattering <= 10' cells, no crash."""
    with Evaluator() as ev:
        table = compare(["two_link"], ["ctc_pd", "bl_smc"], 2, tmp_path, ev, scenario=SHORT, plants=1, heldout=2,
                        budget="chattering=10", replays=False)  # fmt: skip
    tuned = [r for r in table["rows"] if r["gains"] == "tuned"]
    assert tuned and all(r["reason"] == "no feasible trial at chattering <= 10" for r in tuned)
    assert all(r["verdict"] is None and r["rank"] is None for r in tuned)
    cell = table["cells"][1]
    assert cell["summary"] == "no feasible trial" and set(cell["infeasible"]) == {"ctc_pd", "bl_smc"}
    assert "no feasible trial" in (tmp_path / "compare.md").read_text()


def test_identical_methods_up_to_the_seed_are_tied(tmp_path):
    """One controller listed twice, tuned with two seeds (one trial: its default gains), is tied in every cell.

    (The budget lies above both entries' default level; at auto budgets the lowest level is one entry's
    default level on its own tuning plants, which the other entry's plants may exceed.)
    """
    with Evaluator() as ev:
        table = compare(["two_link"], ["ctc_pd", "ctc_pd@5"], 1, tmp_path, ev, scenario=SHORT, plants=2, heldout=4,
                        budget="chattering=1e8", replays=False, figures=False)  # fmt: skip
    ok = [r for r in table["rows"] if r["feasible"]]
    assert {r["method"] for r in ok} == {"ctc_pd", "ctc_pd@5"}
    for r in ok:
        assert r["verdict"] == "tied" and r["ci95_ratio_to_best"] == [1.0, 1.0]
    assert len(ok) == 4 and all(c["summary"].startswith("tied: ") for c in table["cells"])
    seeds = {
        json.dumps(Tuner("two_link", "ctc_pd", SHORT, seed=s, plants=2, storage="sqlite://").seeds) for s in (0, 5)
    }
    assert len(seeds) == 2  # the two entries were tuned on different plants


class _Interrupting(Evaluator):
    """A real serial evaluator that raises KeyboardInterrupt at its n-th gather (Ctrl-C at that moment)."""

    def __init__(self, after: int) -> None:
        super().__init__()
        self.after, self.gathers, self.cases = after, 0, 0

    def submit(self, cases, keep_results=False):  # type: ignore[no-untyped-def]
        self.cases += len(cases)
        return super().submit(cases, keep_results)

    def gather(self, batch):  # type: ignore[no-untyped-def]
        self.gathers += 1
        if self.gathers == self.after:
            raise KeyboardInterrupt
        return super().gather(batch)


def test_interrupted_comparison_resumes_keeping_finished_cells(tmp_path):
    """Ctrl-C at the second robot's first held-out batch, then the same call: finished work is not run again.

    The resumed call runs no trial and nothing of the first robot, only the second robot's held-out cases,
    and gives the same rows as an uninterrupted comparison.
    """
    args = (["two_link", "ur5"], ["ctc_pd"], 2)
    kw = {"scenario": SHORT, "plants": 1, "heldout": 2, "replays": False, "figures": False}

    def distinct(table, robot):  # the parameter sets a robot's held-out runs evaluate
        return {json.dumps(r["params"], sort_keys=True) for r in table["rows"] if r["robot"] == robot and r["feasible"]}

    with _Interrupting(after=10**9) as ev:
        full = compare(*args, tmp_path / "full", ev, **kw)
    per_robot = 2 + len(distinct(full, "two_link"))  # gathers: 2 trials (serially one at a time), then held out
    with _Interrupting(after=per_robot + 3) as ev, pytest.raises(KeyboardInterrupt):
        compare(*args, tmp_path / "cut", ev, **kw)
    first = json.loads((tmp_path / "cut" / "compare.json").read_text())
    assert {r["robot"] for r in first["rows"]} == {"two_link"}  # the finished robot was written
    with _Interrupting(after=10**9) as ev:
        resumed = compare(*args, tmp_path / "cut", ev, **kw)
    assert ev.cases == len(distinct(full, "ur5")) * 2  # only the second robot's held-out cases ran
    assert resumed["rows"] == full["rows"] and resumed["cells"] == full["cells"]


def test_bad_input_is_named(tmp_path, capsys):
    """Unknown budget metric, bad levels, unknown search, duplicate methods, too few held-out cases: one line each."""
    base = ["compare", "--robots", "two_link", "--methods", "ctc_pd", "--out", str(tmp_path)]
    cases = [
        (["--budget", "rmse=auto"], "valid budget metrics: chattering, effort, peak_torque, saturation"),
        (["--budget", "chattering=1e3,x"], "is not a number"),
        (["--budget", "effort=-1"], "must be a finite number >= 0"),
        (["--heldout", "1"], "at least 2 held-out cases"),
        (["--objective", "rmse,chattering"], "ranks by one tracking objective"),
        (["--methods", "ctc_pd,ctc_pd"], "listed twice"),
        (["--methods", "ctc_pd@x"], "integer tuning seed"),
        (["--methods", "nope"], "nope"),
    ]
    for extra, message in cases:
        assert main([*base, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and err.count("\n") == 1, (extra, err)
    assert not (tmp_path / "compare.json").exists()
    with pytest.raises(ParameterError, match="valid searches: front, constrained"):
        compare(["two_link"], ["ctc_pd"], 1, tmp_path, Evaluator(), search="grid")


def test_pruned_trials_stop_early_and_repeat(tmp_path):
    """Pruned studies: trials stopped after their first cases count as finished, and the same seed repeats them.

    ctc_pd on two_link, K = 3: after the random start-up the median pruner stops some trials after one or two
    cases (state PRUNED, with the reason); the study still ends with exactly 12 finished trials.
    """
    runs = []
    for i in range(2):
        tuner = Tuner(
            "two_link", "ctc_pd", SHORT, plants=3, seed=2, prune=True, storage=storage_url(None, tmp_path / str(i))
        )
        with Evaluator() as ev:
            study = tuner.optimize(12, ev)
        assert len(tuner.finished(study)) == 12
        runs.append([(t.number, t.state.name, t.params) for t in sorted(study.trials, key=lambda t: t.number)])
        pruned = [t for t in study.trials if t.state.name == "PRUNED"]
        assert pruned, "no trial was pruned"
        for t in pruned:
            assert "worse than the median" in t.user_attrs["pruned"] and len(t.user_attrs["case_runs"]) < 3
    assert runs[0] == runs[1]


def test_diverged_case_stops_a_pruned_trial_at_once(tmp_path):
    """With pruning, a case that diverges ends its trial at once: the trial's other cases never run."""
    paper = replace(get_scenario("realistic"), name="unstable", duration=0.5, metric_t0=0.1, torque_limit=None)
    fixed = {"scheme": "gl", "allow_unstable": True}
    space = get_controller("method1").space.narrowed(alpha=0.1, a=(50.0, 300.0))  # diverges within milliseconds
    tuner = Tuner("two_link", "method1", paper, space=space, fixed=fixed, plants=3, prune=True,
                  storage=storage_url(None, tmp_path))  # fmt: skip
    with Evaluator() as ev:
        study = tuner.optimize(3, ev)
    for t in study.trials:
        if t.user_attrs.get("default_gains"):
            continue
        assert t.state.name == "PRUNED" and "diverged" in t.user_attrs["pruned"], t.user_attrs
        assert len(t.user_attrs["case_runs"]) == 1


@pytest.mark.slow
def test_compare_on_a_dask_cluster_by_address(tmp_path):
    """The same command with --executor dask --scheduler ADDRESS runs on a real local cluster of two workers."""
    import distributed

    scen = tmp_path / "short.toml"
    scen.write_text('base = "realistic"\nname = "short"\nduration = 0.3\nmetric_t0 = 0.1\n')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cl:
        cmd = [sys.executable, "-m", "fnftsm", "compare", "--robots", "two_link", "--methods", "ctc_pd,bl_smc",
               "--trials", "2", "--plants", "1", "--heldout", "2", "--scenario", str(scen), "--no-replays",
               "--executor", "dask", "--scheduler", cl.scheduler_address, "--out", str(tmp_path / "out")]  # fmt: skip
        proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        workers = set(cl.scheduler_info["workers"])
    table = json.loads((tmp_path / "out" / "compare.json").read_text())
    assert table["executor"] == f"dask({cl.scheduler_address})"
    study = optuna.load_study(study_name="two_link-ctc_pd-short-front-rmse-chattering",
                              storage=f"sqlite:///{tmp_path / 'out' / 'study.db'}")  # fmt: skip
    used = {w for t in study.trials for w in t.user_attrs.get("workers", [])}
    assert len(workers) == 2 and used  # the cases ran on the cluster's workers (host:pid of each)


def test_agreement_of_two_runs_cell_by_cell():
    """Cells agree on the same winner or the same tie, budgets matched by position; default cells left out."""
    from fnftsm.tuning.comparison import agreement

    def cells(*bests):
        out = [{"robot": "ur5", "budget": None, "summary": "-", "best": ["x"]}]
        for i, b in enumerate(bests):
            out.append({"robot": "ur5", "budget": {"metric": "chattering", "value": 10.0 * (i + 1)}, "summary": "-",
                        "best": b})  # fmt: skip
        return {"cells": out}

    res = agreement(cells(["a"], ["a", "b"], ["b"]), cells(["a"], ["b", "a"], ["a", "b"]))
    assert (res["cells"], res["same"]) == (3, 2) and res["fraction"] == pytest.approx(2 / 3)
    assert [d["same"] for d in res["details"]] == [True, True, False]


def test_refusals_that_differ_only_in_numbers_count_as_one_reason():
    """A memory refusal names the memory available at that moment: two trials refused by it are one reason.

    The bug: the refusals were grouped by their exact text, so under a changing memory load "2 of 2 trials
    were refused" became "1 of 2 trials ... (1 other reasons)" (a one-in-ten failure of the CLI test).
    """
    tuner = Tuner("two_link", "ctc_pd", SHORT, plants=1, storage="sqlite://")
    study = optuna.create_study()
    for avail, kind in (("11.2", "memory"), ("10.7", "memory"), ("9.1", "memory"), ("3", "other")):
        trial = study.ask()
        trial.set_user_attr("infeasible", f"ResourceLimitError: needs 74.5 GiB; the limit is {avail} GiB ({kind})")
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
    text = tuner._no_complete_trial(study)
    assert "3 of 4 trials were refused with: ResourceLimitError: needs 74.5 GiB; the limit is 11.2 GiB (memory)" in text
    assert "(1 other reasons)" in text

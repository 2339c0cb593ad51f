"""Tests of fnftsm.report: the standalone HTML report of simulate, paper, study, tune and compare outputs.

Input directories are written by the real writers where they exist (the ``simulate`` CLI, the paper
case's ``run_table1``, ``monte_carlo``); ``tune`` and ``compare`` directories are written here in the
layout their issue specifies. Pages are opened in headless Chromium (Playwright, as the replay tests):
no JavaScript error, no network request, every figure drawn, every number traced back to its file.
"""

from __future__ import annotations

import csv
import html
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fnftsm._io import atomic_write_json
from fnftsm.errors import ParameterError, ReportInputError, ReportSizeWarning
from fnftsm.figures.analysis import envelope, minmax_decimate, param_importances, pareto_mask, parse_trials
from fnftsm.report import report_directory, write_report
from fnftsm.report.page import fmt
from fnftsm.result import Result
from tests.test_replay import PageProbe, browser  # noqa: F401  (the module's Chromium fixture)

# ----------------------------------------------------------------------------- input directories


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("report")


@pytest.fixture(scope="module")
def sim_dir(work: Path) -> Path:
    """A 0.5 s ``simulate`` run of method 1 on the paper's arm, written by the CLI."""
    from fnftsm.cli import main

    out = work / "sim"
    assert main(["simulate", "--duration", "0.5", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def diverged_dir(work: Path) -> Path:
    """A ``simulate`` run that diverges: method 1 on full-memory Grünwald–Letnikov at 1 kHz fails its stability check.

    (Its per-step velocity factor is about 30; forced with --allow-unstable it diverges within 50 ms.)
    """
    from fnftsm.cli import main

    out = work / "diverged"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        argv = ["simulate", "--method", "method1", "--scheme", "gl", "--allow-unstable", "--duration", "1"]
        assert main([*argv, "--out", str(out)]) == 3
    return out


@pytest.fixture(scope="module")
def paper_dir(work: Path) -> Path:
    """The paper case's files (table1.json, table1_realistic.json, method1-3.npz) for 2.1 s sampled runs."""
    from fnftsm.paper import run_realistic, run_table1

    out = work / "paper"
    table, results = run_table1(mode="sampled", duration=2.1)  # Table 1's RMSE window starts at 2 s
    realistic, _ = run_realistic(duration=2.1)
    atomic_write_json(out / "table1.json", table)
    atomic_write_json(out / "table1_realistic.json", realistic)
    for name, r in results.items():
        r.save(out / f"{name}.npz")
    return out


@pytest.fixture(scope="module")
def study_dir(work: Path) -> Path:
    """A Monte Carlo study of methods 1 and 3 (3 plants each, 0.5 s), as examples/two_link_monte_carlo.py writes it."""
    from fnftsm.dynamics import RandomPerturbation
    from fnftsm.paper import paper_case
    from fnftsm.studies import monte_carlo

    out = work / "mc"
    for method in ("method1", "method3"):
        base = paper_case(method, mode="sampled", duration=0.5, dt=1e-3, metric_t0=0.25)
        study = monte_carlo(base, 3, perturbation=RandomPerturbation(mass=0.1, inertia=0.1), seed=7)
        study.to_json(out / f"mc_{method}.json")
    return out


def _score(rmse: float, chat: float, diverged: int = 0) -> dict[str, Any]:
    return {
        "n": 8,
        "diverged": diverged,
        "rmse_median_rad": rmse,
        "rmse_p95_rad": 2.5 * rmse,
        "chattering_median": chat,
        "effort_rms_median": 41.5,
        "peak_torque_median": 150.25,
        "saturation_median": 0.015,
    }


@pytest.fixture(scope="module")
def tune_dir(work: Path) -> Path:
    """A ``tune`` directory as ``tune`` writes it: best.json and trials.csv by the tuning writer, one trial infeasible.

    The trials are real Optuna trials (added to an in-memory study) with made-up values: the value
    depends on ``a`` only, so the importances must rank ``a`` first.
    """
    import optuna
    from optuna.distributions import CategoricalDistribution, FloatDistribution
    from optuna.trial import TrialState, create_trial

    from fnftsm.tuning.objectives import parse_objective
    from fnftsm.tuning.outputs import write_trials_csv

    out = work / "tune"
    out.mkdir(parents=True, exist_ok=True)
    space = {"a": FloatDistribution(10.0, 100.0), "alpha": FloatDistribution(0.05, 0.9)}
    space["pq"] = CategoricalDistribution(["3/5", "5/7"])
    study = optuna.create_study(storage=None)
    rng = np.random.default_rng(3)
    for k in range(12):
        a, alpha = float(rng.uniform(10, 100)), float(rng.uniform(0.05, 0.9))
        failed = k == 4
        study.add_trial(
            create_trial(
                state=TrialState.FAIL if failed else TrialState.COMPLETE,
                value=None if failed else 1e-3 / a + 1e-5 * rng.uniform(),
                params={"a": a, "alpha": alpha, "pq": ["3/5", "5/7"][k % 2]},
                distributions=space,
                user_attrs={"infeasible": "sampled-data stability check: dt * gain >= 2"} if failed else {},
            )
        )
    spec = parse_objective("rmse")
    write_trials_csv(out / "trials.csv", study.trials, spec, list(space))
    best_trial = study.best_trial
    best = {
        "robot": "two_link",
        "method": "method1",
        "scenario": "realistic",
        "params": {"a": 83.5, "b": 4.25, "alpha": 0.35, "p": 3, "q": 5},
        "tuning": {
            "objective": "rmse",
            "aggregate": "mean",
            "seed": 11,
            "trials": 12,
            "values": {"rmse": best_trial.value},
            "space_params": dict(best_trial.params),
        },
        "heldout": {"default": _score(2.0e-3, 900.0), "tuned": _score(1.5e-4, 650.0, diverged=1)},
    }
    atomic_write_json(out / "best.json", best)
    return out


@pytest.fixture(scope="module")
def compare_dir(work: Path) -> Path:
    """A ``compare`` directory in the layout of the comparison issue: 2 robots, 2 methods, default and 1 budget."""
    out = work / "compare"
    rows, cells = [], []
    for robot, scale in (("ur5", 1.0), ("two_link", 0.1)):
        for method, m in (("method1", 1.0), ("bl_smc", 0.3)):
            for gains, rmse, chat in (("default", 2e-3, 800.0), ("tuned", 2e-4, 500.0)):
                score = _score(rmse * scale * m, chat * m)
                rows.append(
                    {
                        "robot": robot,
                        "method": method,
                        "gains": gains,
                        **score,
                        "feasible": True,
                        "budget": None if gains == "default" else {"metric": "chattering", "value": 600.0},
                        "objective_median": score["rmse_median_rad"],
                        "metric_median": score["chattering_median"],
                        "rank": 1 if method == "bl_smc" else 2,
                        "verdict": "best" if method == "bl_smc" else "worse",
                        "ci95_ratio_to_best": [1.0, 1.0] if method == "bl_smc" else [2.5, 4.1],
                        "p_value": None if method == "bl_smc" else 0.008,
                    }
                )
        for budget in (None, {"metric": "chattering", "value": 600.0}):
            cells.append({"robot": robot, "budget": budget, "summary": "bl_smc best", "best": ["bl_smc"]})
    rows[-1]["diverged"] = 2
    atomic_write_json(
        out / "compare.json",
        {"scenario": "realistic", "trials": 4, "rows": rows, "cells": cells,
         "budgets": {"ur5": [600.0], "two_link": [600.0]}, "settings": {"budget": "chattering=auto"}},
    )  # fmt: skip
    return out


# ----------------------------------------------------------------------------- browser checks


def _walk(data: Any, key: list[Any]) -> Any:
    for k in key:
        data = data[k]
    return data


def _open(browser: Any, page: Path) -> PageProbe:  # noqa: F811
    probe = PageProbe(browser)
    probe.page.set_viewport_size({"width": 1280, "height": 900})
    probe.page.goto(page.as_uri())
    return probe


def _check_page(probe: PageProbe, min_figures: int) -> dict[str, Any]:
    """No JS error, no request, every figure drawn, every traced number equal to its file's; returns counts."""
    figs = probe.page.evaluate(
        """() => Array.from(document.querySelectorAll('svg.figure')).map(s => {
            const r = s.getBoundingClientRect();
            return {w: r.width, h: r.height, paths: s.querySelectorAll('path, use').length, key: s.dataset.key};
        })"""
    )
    assert len(figs) >= min_figures
    for f in figs:
        assert f["w"] > 300 and f["h"] > 100, f"figure {f['key']} is not drawn: {f}"
        assert f["paths"] > 10, f"figure {f['key']} holds no drawing"
    cells = probe.page.evaluate(
        """() => Array.from(document.querySelectorAll('td[data-source][data-key]')).map(c => (
            {source: c.dataset.source, key: c.dataset.key, value: c.dataset.value, text: c.textContent}))"""
    )
    files: dict[str, Any] = {}
    for c in cells:
        if c["source"] not in files:
            files[c["source"]] = json.loads(Path(c["source"]).read_text())
        expected = _walk(files[c["source"]], json.loads(c["key"]))
        # The cell carries the file's number exactly (JSON round trip), and shows it to 3 digits.
        assert json.loads(c["value"]) == expected, c
        assert c["text"].strip() not in {"", "–"}
    assert probe.js_errors() == [] and probe.requests == []
    return {"figures": len(figs), "cells": len(cells), "sources": set(files)}


def _replay_plays(probe: PageProbe, index: int = 0) -> dict[str, Any]:
    """The embedded replay loads its scene and its animation clock advances."""
    frame_el = probe.page.locator("div.replay iframe").nth(index)
    frame_el.scroll_into_view_if_needed()
    frame = frame_el.element_handle().content_frame()
    assert frame is not None
    frame.wait_for_function("typeof viewer !== 'undefined' && viewer.animator.actions.length > 0", timeout=30_000)
    # Play from the start, as the page's play control does, and watch the clock (the runs here are short,
    # so the autoplayed animation may be over already).
    frame.evaluate("viewer.animator.reset(); viewer.animator.play();")
    frame.wait_for_function("viewer.animator.time > 0.05", timeout=15_000)
    info: dict[str, Any] = frame.evaluate(
        "({actions: viewer.animator.actions.length, "
        "duration: viewer.animator.duration, nodes: Object.keys(viewer.scene_tree.find(['meshcat']).children)})"
    )
    assert info["actions"] > 0
    return info


# ----------------------------------------------------------------------------- pages per input kind


@pytest.mark.browser
def test_run_page(browser: Any, sim_dir: Path, work: Path) -> None:  # noqa: F811
    """A simulate run: metrics table from metrics.json, six figures, a replay that plays."""
    out = write_report([sim_dir], work / "run.html")
    probe = _open(browser, out)
    try:
        found = _check_page(probe, min_figures=6)
        assert found["sources"] == {str(sim_dir / "metrics.json")}
        metrics = json.loads((sim_dir / "metrics.json").read_text())
        per_joint = [k for k, v in metrics.items() if isinstance(v, list)]
        assert found["cells"] == 2 * len(per_joint)
        info = _replay_plays(probe)
        np.testing.assert_allclose(info["duration"], 0.5, rtol=1e-6)
        assert probe.js_errors() == []
    finally:
        probe.close()


@pytest.mark.browser
def test_diverged_run_is_shown_with_time_and_reason(browser: Any, diverged_dir: Path, work: Path) -> None:  # noqa: F811
    """A diverged run is marked as such, with the time and the check that tripped, and still plotted."""
    out = write_report(diverged_dir, work / "diverged.html")
    text = out.read_text()
    assert '<span class="badge bad">diverged</span>' in text
    meta = Result.load(diverged_dir / "run.npz").metadata
    assert f"at t = {fmt(meta['diverged_at_s'])} s: " in text  # the page's own number format
    assert html.escape(meta["divergence"]) in text
    probe = _open(browser, out)
    try:
        _check_page(probe, min_figures=4)
    finally:
        probe.close()


@pytest.mark.browser
def test_paper_page(browser: Any, paper_dir: Path, work: Path) -> None:  # noqa: F811
    """The paper case: Table 1 beside the paper's values and ratios, the realistic table, figures, a 3-run replay."""
    from fnftsm.paper import PAPER_TABLE1

    out = write_report([paper_dir], work / "paper.html")
    assert out.stat().st_size < 15 * 2**20
    probe = _open(browser, out)
    try:
        found = _check_page(probe, min_figures=6)
        assert found["sources"] == {str(paper_dir / "table1.json"), str(paper_dir / "table1_realistic.json")}
        # The paper's values shown are fnftsm.paper's data, and each ratio is fnftsm / paper.
        rows = probe.page.evaluate(
            """() => Array.from(document.querySelectorAll('table.table1')[0].querySelectorAll('tbody tr')).map(
                tr => Array.from(tr.querySelectorAll('td')).map(td => ({v: td.dataset.value, t: td.textContent})))"""
        )
        table = json.loads((paper_dir / "table1.json").read_text())
        ours = table["methods"]["method1"]["rmse_after_2s_rad"][0]
        paper = PAPER_TABLE1["method1"]["rmse_after_2s_rad"][0]
        rmse_row = rows[2]
        assert json.loads(rmse_row[2]["v"]) == ours
        assert rmse_row[3]["t"].replace("·10", "e").replace("−", "-") == f"{paper:.2e}".replace("e-05", "e-5")
        np.testing.assert_allclose(float(rmse_row[4]["t"]), ours / paper, rtol=5e-3)  # 3 digits shown
        info = _replay_plays(probe)
        assert info["nodes"] == ["method1", "method2", "method3"]
    finally:
        probe.close()


@pytest.mark.browser
def test_study_page(browser: Any, study_dir: Path, work: Path) -> None:  # noqa: F811
    """A Monte Carlo directory: medians and percentiles from the StudyResult JSON, distributions, trade-off."""
    out = write_report([study_dir], work / "mc.html")
    probe = _open(browser, out)
    try:
        found = _check_page(probe, min_figures=2)
        assert found["sources"] == {str(study_dir / "mc_method1.json"), str(study_dir / "mc_method3.json")}
        assert found["cells"] > 30
    finally:
        probe.close()


@pytest.mark.browser
def test_tune_and_compare_pages(
    browser: Any,  # noqa: F811
    tune_dir: Path,
    compare_dir: Path,
    sim_dir: Path,
    work: Path,
) -> None:
    """Tune and compare together: held-out scores, the failed trial and its reason, history, importances, replay."""
    from fnftsm.replay import record_replay
    from fnftsm.result import Result

    # compare writes replays of the median held-out runs; one recorded replay stands for them here.
    record_replay(Result.load(sim_dir / "run.npz"), compare_dir / "replay_two_link.html", labels=["median run"])
    out = write_report([tune_dir, compare_dir], work / "tune.html")
    text = out.read_text()
    assert "sampled-data stability check: dt * gain &gt;= 2" in text
    probe = _open(browser, out)
    try:
        found = _check_page(probe, min_figures=3)
        assert found["sources"] == {str(tune_dir / "best.json"), str(compare_dir / "compare.json")}
        keys = probe.page.evaluate("Array.from(document.querySelectorAll('svg.figure')).map(s => s.dataset.key)")
        assert any("history" in k for k in keys) and any("importances" in k for k in keys)
        assert any("compare" in k for k in keys)
        bad = probe.page.evaluate("Array.from(document.querySelectorAll('td.bad')).map(td => td.textContent)")
        assert "1" in bad and "2" in bad and "INFEASIBLE" in bad  # diverged held-out cases and the infeasible trial
        assert _replay_plays(probe)["nodes"] == ["median_run"]
    finally:
        probe.close()


# ----------------------------------------------------------------------------- size guard, atomicity


def test_size_guard_links_the_replay(paper_dir: Path, tmp_path: Path) -> None:
    """Past max_bytes the replay is written beside the page and linked, with a warning; the page has no iframe."""
    with pytest.warns(ReportSizeWarning, match="linked instead of embedded"):
        out = write_report(paper_dir, tmp_path / "small.html", max_bytes=2**20)
    page = out.read_text()
    side = tmp_path / "small_replay1.html"
    assert "<iframe" not in page and 'href="small_replay1.html"' in page
    assert 'id="fnftsm-replay-info"' in side.read_text()[:20000]


def test_hard_limit_refuses_and_writes_nothing(paper_dir: Path, tmp_path: Path) -> None:
    """A page past hard_max_bytes even with its replays linked is refused; no file appears."""
    with pytest.raises(ParameterError, match="hard_max_bytes"):
        write_report(paper_dir, tmp_path / "r.html", replays="link", max_bytes=1000, hard_max_bytes=1000)
    assert list(tmp_path.iterdir()) == []


def test_report_directory_and_rerun(paper_dir: Path, tmp_path: Path) -> None:
    """report_directory writes DIR/report.html; running it again ignores the report and its linked replay."""
    d = tmp_path / "paper"
    shutil.copytree(paper_dir, d)
    with pytest.warns(ReportSizeWarning):
        first = report_directory(d, max_bytes=2**20)
    assert first == d / "report.html" and (d / "report_replay1.html").exists()
    second = report_directory(d, replays="none")
    assert "report_replay1.html" not in second.read_text()


def test_import_loads_neither_matplotlib_nor_meshcat() -> None:
    """Importing fnftsm.report (and building the CLI parser) loads neither matplotlib nor meshcat."""
    code = (
        "import sys, fnftsm.report, fnftsm.cli.report, fnftsm.cli; fnftsm.cli.build_parser(); "
        "print(any(m.split('.')[0] in ('meshcat', 'matplotlib') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_bad_arguments(sim_dir: Path, tmp_path: Path) -> None:
    """Unknown replay modes and non-positive limits are refused with the valid values."""
    with pytest.raises(ParameterError, match="auto, link, none"):
        write_report(sim_dir, tmp_path / "x.html", replays="inline")
    with pytest.raises(ParameterError, match="fps"):
        write_report(sim_dir, tmp_path / "x.html", fps=0)
    with pytest.raises(ReportInputError, match="does not exist"):
        write_report(tmp_path / "nowhere", tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


# ----------------------------------------------------------------------------- bad input through the CLI


def _cli(*argv: str, pre: str = "") -> subprocess.CompletedProcess[str]:
    code = pre + "import sys; from fnftsm.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, env=os.environ.copy())


def _one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


def test_cli_bad_inputs(sim_dir: Path, study_dir: Path, tmp_path: Path) -> None:
    """Foreign, truncated and corrupted inputs: exit 2, one line naming the file and the fix, nothing written."""
    out = tmp_path / "out" / "r.html"
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("not fnftsm")
    _one_line_error(_cli("report", str(foreign), "--out", str(out)), str(foreign), "holds nothing fnftsm wrote")

    truncated = tmp_path / "truncated"
    shutil.copytree(sim_dir, truncated)
    data = (truncated / "run.npz").read_bytes()
    (truncated / "run.npz").write_bytes(data[: len(data) // 2])
    _one_line_error(_cli("report", str(truncated), "--out", str(out)), str(truncated / "run.npz"), "re-run")

    corrupt = tmp_path / "corrupt"
    shutil.copytree(sim_dir, corrupt)
    text = (corrupt / "metrics.json").read_text()
    (corrupt / "metrics.json").write_text(text[: len(text) // 2])
    _one_line_error(_cli("report", str(corrupt), "--out", str(out)), str(corrupt / "metrics.json"), "not valid JSON")

    study = tmp_path / "study"
    shutil.copytree(study_dir, study)
    text = (study / "mc_method3.json").read_text()
    (study / "mc_method3.json").write_text(text[:-200])
    _one_line_error(_cli("report", str(study), "--out", str(out)), str(study / "mc_method3.json"))

    _one_line_error(_cli("report", str(tmp_path / "missing"), "--out", str(out)), "does not exist")
    assert not out.parent.exists()


def test_cli_missing_matplotlib(sim_dir: Path, tmp_path: Path) -> None:
    """Without matplotlib the CLI names the plot extra in one line and writes nothing."""
    out = tmp_path / "r.html"
    proc = _cli("report", str(sim_dir), "--out", str(out), pre="import sys; sys.modules['matplotlib'] = None; ")
    _one_line_error(proc, 'pip install "fnftsm[plot]"')
    assert not out.exists()


def test_cli_writes_the_report(sim_dir: Path, tmp_path: Path) -> None:
    """The CLI (python -m fnftsm report DIR --out FILE) writes the page and says where."""
    out = tmp_path / "r.html"
    proc = subprocess.run(
        [sys.executable, "-m", "fnftsm", "report", str(sim_dir), "--out", str(out), "--replays", "none"],
        capture_output=True,
        text=True,
        env=os.environ.copy(),
    )
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stdout
    page = out.read_text()
    assert "python -m fnftsm report" in page and "<iframe" not in page


# ----------------------------------------------------------------------------- analysis


def test_minmax_decimation_keeps_the_extremes() -> None:
    """Decimated curves keep every bin's min and max: the band of a chattering signal is unchanged."""
    t = np.linspace(0.0, 10.0, 100_001)
    y = np.sin(t) + 0.1 * np.sign(np.sin(2000 * t))
    td, yd = minmax_decimate(t, y, 2000)
    assert td.size <= 2002 and np.all(np.diff(td) > 0)
    np.testing.assert_allclose([yd.min(), yd.max()], [y.min(), y.max()], rtol=0, atol=0)
    te, ye = envelope(t, np.abs(y), 500)
    assert te.size == ye.size <= 500
    np.testing.assert_allclose(ye.max(), np.abs(y).max(), rtol=0, atol=0)


def test_pareto_front() -> None:
    """Points dominated in both coordinates are off the front; NaN points never on it."""
    x = np.array([1.0, 2.0, 3.0, 2.5, np.nan, 0.5])
    y = np.array([3.0, 1.0, 0.5, 2.0, 0.1, 4.0])
    assert pareto_mask(x, y).tolist() == [True, True, True, False, False, True]


def test_importances_rank_the_parameter_that_matters(tune_dir: Path) -> None:
    """The objective depends on a only (value = 1e-3 / a + noise): a ranks first, with |rho| near 1."""
    with open(tune_dir / "trials.csv", newline="") as fh:
        trials = parse_trials(list(csv.DictReader(fh)), ["rmse"], ["a", "alpha", "pq"])
    assert int((~trials.complete).sum()) == 1 and trials.reason[4].startswith("sampled-data")
    imp = param_importances(trials)
    assert imp[0][0] == "a" and imp[0][1] > 0.9 and {m for _, _, m in imp} == {"|rho|", "eta"}


def test_the_importance_chart_names_every_bar() -> None:
    """Nine parameters give nine labelled bars (the shared layer's tick locator kept five of the nine labels)."""
    from fnftsm.figures import studies
    from fnftsm.report.page import figure

    items = [(f"param{k}", 1.0 - 0.1 * k, "|rho|") for k in range(9)]
    block = figure("imp", studies.importances(items, "rmse"))
    assert block.startswith('<figure id="fig-imp">')
    assert all(f"param{k} (|rho|)" in html.unescape(block) for k in range(9))


def test_a_joint_name_with_dollars_is_drawn_literally(tmp_path: Path) -> None:
    """A valid URDF joint name such as 'j$^$' is text, not mathtext: the report is written and shows the name."""
    import fnftsm
    from fnftsm import metrics
    from fnftsm.control.registry import get_controller
    from fnftsm.reference import SinusoidReference
    from tests.test_bad_input import chain_urdf

    urdf = tmp_path / "d.urdf"
    urdf.write_text(chain_urdf(2, name="j$^$"))
    robot = fnftsm.load_robot(urdf, geometry=False)
    run = fnftsm.simulate(
        robot, get_controller("ctc_pd").build(robot, 1e-3), SinusoidReference(np.zeros(2), 0.1, 0.5), duration=0.2
    )
    d = tmp_path / "run"
    d.mkdir()
    run.save(d / "run.npz")
    atomic_write_json(d / "metrics.json", {"status": "complete", **metrics.summary(run, t0=0.1)})
    page = write_report(d, tmp_path / "r.html", replays="none").read_text()
    assert "j$^$0" in html.unescape(page)

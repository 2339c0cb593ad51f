"""The paper case: Table 1 layout and ranking, examples/two_link.py and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fnftsm.paper import PAPER_TABLE1, format_table1, ranking_holds, run_table1

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quick_table():
    """Table 1 from a 3 s continuous-time run (the --quick setting)."""
    return run_table1(duration=3.0)


def test_ranking_on_every_row(quick_table):
    """Method 1 < method 3 < method 2 on first-reach time and RMSE, both joints (the paper's claim)."""
    table, _ = quick_table
    assert all(ranking_holds(table).values()), ranking_holds(table)


def test_method1_first_reach_near_paper(quick_table):
    """Method 1 first reaches |e| <= 0.01 rad within 25 % of the paper's 0.41 / 0.39 s."""
    table, _ = quick_table
    ours = np.array(table["methods"]["method1"]["first_reach_s"])
    np.testing.assert_allclose(ours, PAPER_TABLE1["method1"]["first_reach_s"], rtol=0.25)


def test_table_layout(quick_table):
    """table1.json's layout: assumptions, paper, methods with per-joint lists."""
    table, _ = quick_table
    for key in (
        "mode",
        "duration_s",
        "control_period_s",
        "ndo_gain",
        "fractional_scheme",
        "semantics",
        "oustaloup_band_rad_s",
        "oustaloup_order",
        "initial_state_q1_dq1_q2_dq2",
    ):
        assert key in table["assumptions"]
    assert table["assumptions"]["initial_state_q1_dq1_q2_dq2"] == [0.0, 3.0, 1.0, 0.0]
    for m in ("method1", "method2", "method3"):
        assert set(table["methods"][m]) == {"first_reach_s", "settling_s", "rmse_after_2s_rad"}
        assert len(table["methods"][m]["first_reach_s"]) == 2
    assert "0.410" in format_table1(table)  # the paper's value is shown beside ours
    json.dumps(table)  # strict JSON


def test_paper_values_are_not_outputs(quick_table):
    """The measured entries differ from the paper's (they are computed, not copied)."""
    table, _ = quick_table
    for m, rows in PAPER_TABLE1.items():
        for key, vals in rows.items():
            assert table["methods"][m][key] != vals


@pytest.mark.slow
def test_example_quick_writes_everything(tmp_path):
    """`examples/two_link.py --quick --out DIR` exits 0 (ranking holds) and writes the tables, figures, runs."""
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "two_link.py"), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = {
        "table1.json",
        "table1.md",
        "fig2_tracking.png",
        "fig3_error.png",
        "fig4_control.png",
        "fig5_disturbance.png",
        "method1.npz",
        "method2.npz",
        "method3.npz",
    }
    assert names <= {p.name for p in out.iterdir()}
    data = np.load(out / "method1.npz")
    for key in ("t", "q", "v", "tau", "q_ref", "tau_dist", "tau_hat"):
        assert data[key].shape[0] == data["t"].shape[0]
    assert "Realistic" in proc.stdout and "Ranking method 1 < method 3 < method 2 on every row: True" in proc.stdout
    from PIL import Image

    img = np.asarray(Image.open(out / "fig3_error.png").convert("L"))
    assert img.std() > 10  # not a blank figure


def test_cli_simulate_two_link_and_ur5(tmp_path):
    """`python -m fnftsm simulate` on the built-in arm and the UR5 writes metrics.json and run.npz."""
    for robot, method in (("two_link", "method1"), ("ur5", "ctc_pd")):
        out = tmp_path / robot
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "fnftsm",
                "simulate",
                "--robot",
                robot,
                "--method",
                method,
                "--duration",
                "1.0",
                "--dt",
                "1e-3",
                "--out",
                str(out),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["status"] == "complete" and len(metrics["first_reach_s"]) in (2, 6)
        run = np.load(out / "run.npz")
        assert run["q"].shape == (1001, 2 if robot == "two_link" else 6)


def test_cli_simulate_writes_replay(tmp_path):
    """`simulate --replay PATH` also writes a standalone replay of the run."""
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fnftsm",
            "simulate",
            "--duration",
            "0.5",
            "--out",
            str(out),
            "--replay",
            str(tmp_path / "replay.html"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    html = (tmp_path / "replay.html").read_text()
    assert "<html" in html.lower() and "two_link" in html


def test_cli_diverging_run_keeps_partial(tmp_path):
    """A diverging CLI run exits non-zero, says when, and still writes the partial run."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fnftsm",
            "simulate",
            "--method",
            "method1",
            "--scheme",
            "gl",
            "--allow-unstable",
            "--duration",
            "1.0",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 3
    assert "diverged at t =" in proc.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "diverged"


def test_cli_help_documents_every_option():
    """`--help` of each command documents every option."""
    from fnftsm.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sp in sub.choices.items():
        for action in sp._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, f"{name} {action.option_strings} has no help"


def test_cli_errors_are_clean(tmp_path):
    """An unknown robot gives a one-line error listing valid names, exit code 2."""
    proc = subprocess.run(
        [sys.executable, "-m", "fnftsm", "simulate", "--robot", "nope", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "unknown robot 'nope'" in proc.stderr and "Traceback" not in proc.stderr


def test_one_builder_of_the_paper_case():
    """The `paper` scenario and `run_paper_case` use `paper_case` (one definition); aliases resolve to one case."""
    from dataclasses import replace

    from fnftsm.paper import paper_case, run_paper_case
    from fnftsm.scenarios import get_scenario
    from fnftsm.studies import run_case

    sampled = paper_case("ctc", mode="sampled", duration=0.3)
    assert sampled.controller == "ctc_pd" and (sampled.q0, sampled.v0) == ([0.0, 1.0], [3.0, 0.0])
    assert paper_case("ctc_pd", mode="sampled", duration=0.3) == sampled
    scen = get_scenario("paper").base_case("two_link", "ctc_pd", duration=0.3, metric_t0=0.15)  # the run's 2nd half
    assert replace(scen, label=sampled.label) == sampled
    direct = run_paper_case("method1", mode="sampled", duration=0.3)
    record = run_case(paper_case("method1", mode="sampled", duration=0.3), keep_result=True)
    np.testing.assert_array_equal(direct.q, record["result"].q)  # same case, same run, bit for bit


def test_cli_paper_run_is_the_paper_case(tmp_path):
    """`python -m fnftsm simulate` on two_link runs `paper_case` (reference, disturbance, initial state) bit for bit."""
    from fnftsm.paper import paper_case
    from fnftsm.result import Result
    from fnftsm.studies import run_case

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fnftsm",
            "simulate",
            "--robot",
            "two_link",
            "--duration",
            "0.3",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    cli = Result.load(tmp_path / "run.npz")
    case = run_case(paper_case("method1", mode="sampled", duration=0.3, metric_t0=0.1), keep_result=True)["result"]
    for name in ("q", "v", "tau", "q_ref", "tau_dist"):
        np.testing.assert_array_equal(getattr(cli, name), getattr(case, name), err_msg=name)
    assert np.abs(cli.tau_dist).max() > 0.5  # the paper's 3 sin(2 pi t) N m disturbance is on


def test_table1_in_worker_processes_equals_this_process():
    """Both tables in one batch of worker processes (`run_tables`) equal `run_table1` and `run_realistic` run serially.

    2.5 s runs: Table 1 in sampled mode and the realistic table (limits, noise), bit for bit.
    """
    from fnftsm.paper import run_realistic, run_tables

    serial, runs = run_table1(mode="sampled", duration=2.5)
    real, real_runs = run_realistic(2.5)
    pooled, pruns, preal = run_tables(mode="sampled", duration=2.5, executor="process", max_workers=2)
    assert pooled["methods"] == serial["methods"] and pooled["assumptions"] == serial["assumptions"]
    assert preal is not None and preal["methods"] == real["methods"] and preal["assumptions"] == real["assumptions"]
    for name, r in runs.items():
        np.testing.assert_array_equal(pruns[name].q, r.q)
        np.testing.assert_array_equal(pruns[name].tau, r.tau)
        assert pruns[name].metadata["paper_case"] and pruns[name].metadata["label"] == name
    assert real_runs["method1"].metadata["status"] == "complete"


def test_cli_builds_only_the_command_asked_for():
    """`simulate` parses without importing the modules of the other commands; each command still has its options."""
    code = (
        "import sys\n"
        "from fnftsm.cli import build_parser\n"
        "args = build_parser('simulate').parse_args(['simulate', '--duration', '0.5', '--out', 'x'])\n"
        "print(args.duration, sorted(m for m in sys.modules if m.startswith(('fnftsm.tuning', 'fnftsm.report', "
        "'fnftsm.replay', 'fnftsm.paper', 'fnftsm.cli.table1', 'fnftsm.cli.tune', 'fnftsm.cli.compare', "
        "'fnftsm.cli.replay', 'fnftsm.cli.report'))))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split(maxsplit=1) == ["0.5", "[]\n"]
    for command, option in (("tune", "--trials"), ("report", "--title"), ("replay", "--fps"), ("table1", "--workers")):
        proc = subprocess.run([sys.executable, "-m", "fnftsm", command, "--help"], capture_output=True, text=True)
        assert proc.returncode == 0 and option in proc.stdout, (command, proc.stderr)


def test_table1_markdown_escapes_the_pipes_of_its_cells(quick_table):
    """table1.md is valid Markdown: '|e|' in a label and '|tau|' in a title do not split cells."""
    import re

    table, _ = quick_table
    md = format_table1(table, "Realistic: |tau| <= 800/400 N m") + "\n"
    rows = [line for line in md.splitlines() if line.startswith("|")]
    cells = {len(re.split(r"(?<!\\)\|", line)) for line in rows}
    assert len(cells) == 1, rows  # every row has as many cells as the header
    assert r"\|e\|" in md and r"\|tau\|" in md

"""Task space through the CLI, Case, scenarios, tuning objectives and replays (issue 19)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fnftsm
from fnftsm.errors import InputFileError, ParameterError
from fnftsm.result import Result
from fnftsm.scenarios import load_scenario
from fnftsm.studies import Case
from fnftsm.studies.worker import run_case
from fnftsm.task import CirclePath, solve_path
from fnftsm.task.spec import MAX_PATH_ROWS, parse_path
from fnftsm.tuning.objectives import case_values, parse_objective

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "fnftsm", *args], capture_output=True, text=True, env=env, timeout=600)


def test_cli_simulate_follows_a_circle_and_reports_millimetres(tmp_path: Path) -> None:
    """`simulate --path circle:...` writes the task metrics (mm) in metrics.json and prints the tool RMSE."""
    out = tmp_path / "run"
    proc = _cli(
        "simulate", "--robot", "two_link", "--method", "ctc_pd", "--path", "circle:radius=0.1,period=2",
        "--duration", "2.5", "--out", str(out), "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    printed = json.loads(proc.stdout.splitlines()[0])
    assert "task_rmse_after_2s_mm" in printed
    m = json.loads((out / "metrics.json").read_text())
    assert m["task_frame"] == "tool" and 0 <= m["task_rmse_after_2s_mm"] < 1.0  # computed torque, exact model
    assert m["ik_residual_max_mm"] < 0.1
    run = Result.load(out / "run.npz")
    assert run.metadata["reference"]["type"] == "TaskReference"


def test_cli_refuses_unknown_frames_and_unreachable_paths(tmp_path: Path) -> None:
    """An unknown --frame lists the frames; an unreachable circle names the time and distance; both exit 2, no run."""
    proc = _cli("simulate", "--robot", "ur5", "--path", "circle:radius=0.1,period=4", "--frame", "tool9",
                "--duration", "1", "--out", str(tmp_path / "a"), "--no-progress")  # fmt: skip
    assert proc.returncode == 2 and "tool0" in proc.stderr and "Traceback" not in proc.stderr
    proc = _cli("simulate", "--robot", "ur5", "--path", "circle:radius=1.5,period=8", "--duration", "8",
                "--out", str(tmp_path / "b"), "--no-progress")  # fmt: skip
    assert proc.returncode == 2 and "unreachable at t =" in proc.stderr and "mm" in proc.stderr
    assert not (tmp_path / "b" / "run.npz").exists()
    proc = _cli("simulate", "--robot", "ur5", "--path", "circle:radius=0.1", "--out", str(tmp_path / "c"))
    assert proc.returncode == 2 and "needs period" in proc.stderr


def test_path_specifications_and_files(tmp_path: Path) -> None:
    """Specifications and CSV/JSON files parse into paths; bad ones are refused with the rule."""
    c = parse_path("circle:radius=0.1,period=4,plane=xy,center=0.4/0/0.3")
    assert isinstance(c, CirclePath) and c.center is not None and c.center.tolist() == [0.4, 0.0, 0.3]
    assert parse_path("line:offset=0.1/0/0,duration=2").to_dict()["relative"] is True
    rows = "\n".join(f"{t},{0.4 + 0.1 * np.cos(t)},{0.1 * np.sin(t)},0.3" for t in np.linspace(0, 2, 21))
    (tmp_path / "p.csv").write_text("t,x,y,z\n" + rows)
    assert parse_path(tmp_path / "p.csv").to_dict()["type"] == "samples"
    (tmp_path / "p.json").write_text(json.dumps({"t": [0, 1, 2], "position": [[0.4, 0, 0.3]] * 3}))
    assert parse_path(str(tmp_path / "p.json")).to_dict()["positions"][0] == [0.4, 0, 0.3]
    with pytest.raises(ParameterError, match="unknown key 'radus'"):
        parse_path("circle:radus=0.1,period=4")
    with pytest.raises(ParameterError, match="not a specification"):
        parse_path("spiral:radius=1")
    with pytest.raises(ParameterError, match="no such file"):
        parse_path(tmp_path / "missing.csv")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(InputFileError, match="a directory"):
        parse_path(tmp_path / "dir.csv")
    (tmp_path / "big.csv").write_text("\n".join(f"{i},0,0,0" for i in range(MAX_PATH_ROWS + 1)))
    with pytest.raises(ParameterError, match="over the 100000"):
        parse_path(tmp_path / "big.csv")


def test_case_with_a_path_records_task_metrics(two_link: fnftsm.RobotModel) -> None:
    """A Case with a path round-trips through JSON, and run_case adds the tool metrics to its record."""
    case = Case(controller="ctc_pd", robot="two_link", path="circle:radius=0.05,period=1", duration=1.2, metric_t0=1.0)
    assert Case.from_dict(json.loads(json.dumps(case.to_dict()))) == case
    record = run_case(case)
    assert record["status"] == "complete"
    assert record["metrics"]["task_rmse_after_1s_mm"] < 0.5
    spec = parse_objective("task_rmse")
    assert case_values(record, spec.names, 1.0)["task_rmse"] == record["metrics"]["task_rmse_after_1s_mm"]
    plain = run_case(Case(controller="ctc_pd", robot="two_link", duration=1.2, metric_t0=1.0))
    with pytest.raises(ParameterError, match="task objectives need a tool path"):
        case_values(plain, spec.names, 1.0)


def test_scenario_file_with_a_path(tmp_path: Path) -> None:
    """A TOML scenario may name a path and a frame; its cases carry them."""
    (tmp_path / "circle.toml").write_text(
        'base = "realistic"\npath = "circle:radius=0.1,period=4,plane=xy"\nframe = "tool0"\nduration = 3.0\n'
    )
    scenario = load_scenario(tmp_path / "circle.toml")
    case = scenario.base_case("ur5", "method1")
    assert case.path is not None and case.path["type"] == "circle" and case.frame == "tool0"
    assert case.torque_limit == "urdf"  # the realistic scenario's physical limits stay


def task_result(robot: fnftsm.RobotModel, duration: float, lag: float, label: str) -> Result:
    """A tool-path run without simulating: the 'true' motion is the IK reference delayed by ``lag`` [s]."""
    ref = solve_path(robot, CirclePath(0.1, 4.0), duration=duration)
    t = np.arange(0.0, duration + 1e-9, 1e-3)
    x_ref, v_ref, _ = ref.evaluate_many(t)
    q = np.array([robot.configuration(x) for x in ref.evaluate_many(np.maximum(t - lag, 0.0))[0]])
    q_ref = np.array([robot.configuration(x) for x in x_ref])
    md: dict[str, Any] = {"robot_spec": robot.spec, "robot": robot.name, "controller": label}
    md["reference"] = ref.to_dict()
    return Result.from_arrays(t, q, v_ref, q_ref=q_ref, metadata=md)


@pytest.mark.slow
def test_tune_for_the_tool_error(tmp_path: Path) -> None:
    """`tune --path ... --objective task_rmse` tunes for the tool RMSE [mm] and reports it held out."""
    (tmp_path / "short.toml").write_text('base = "realistic"\nduration = 1.5\nmetric_t0 = 1.0\n')
    proc = _cli(
        "tune", "--robot", "two_link", "--method", "ctc_pd", "--trials", "2", "--plants", "1", "--heldout", "1",
        "--scenario", str(tmp_path / "short.toml"), "--path", "circle:radius=0.05,period=1",
        "--objective", "task_rmse", "--out", str(tmp_path / "out"), "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    best = json.loads((tmp_path / "out" / "best.json").read_text())
    assert set(best["tuning"]["values"]) == {"task_rmse"} and best["tuning"]["values"]["task_rmse"] > 0
    assert best["heldout"]["tuned"]["task_rmse_median_mm"] is not None
    assert best["tuning"]["scenario"]["path"]["type"] == "circle"

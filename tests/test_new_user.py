"""Defects a new user's try of the README and the how-to pages found, each pinned by a test.

Torque limits applied wherever the URDF gives one; a reference's velocity limits checked and every joint
out of its limits named with its unit; ``--confidence`` and ``--cvar-level`` refused before any trial;
``--out DIR/`` naming a directory; the notes of ``simulate`` saying what was chosen; ``table1 --out``
writing the report page as ``examples/two_link.py`` does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fnftsm
from fnftsm.errors import ReferenceLimitWarning
from fnftsm.reference import ConstantReference, SinusoidReference

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)}
INERTIA = "ixx='0.01' iyy='0.01' izz='0.01' ixy='0' ixz='0' iyz='0'"


def _cli(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    quiet = ["--no-progress"] if args[0] in {"simulate", "table1", "tune", "compare"} else []
    return subprocess.run(
        [sys.executable, "-m", "fnftsm", *args, *quiet],
        env=ENV,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _arm(efforts: list[float]) -> str:
    """A planar chain whose joint i has URDF effort limit ``efforts[i]`` (0: none given)."""
    parts = ["<robot name='arm'><link name='base'/>"]
    for i, effort in enumerate(efforts):
        parent = "base" if i == 0 else f"l{i - 1}"
        parts.append(
            f"<link name='l{i}'><inertial><origin xyz='0.1 0 0'/><mass value='1'/><inertia {INERTIA}/></inertial>"
            f"</link><joint name='j{i}' type='revolute'><parent link='{parent}'/><child link='l{i}'/>"
            f"<origin xyz='0.2 0 0'/><axis xyz='0 1 0'/><limit lower='-2' upper='2' effort='{effort}' "
            "velocity='5'/></joint>"
        )
    return "".join(parts) + "</robot>"


def test_auto_torque_limit_applies_the_urdf_limits_where_they_exist(tmp_path: Path) -> None:
    """One joint without an effort limit no longer lifts the limits of the others (before: none applied)."""
    (tmp_path / "arm.urdf").write_text(_arm([0.0, 2.0, 0.5]))
    proc = _cli(["simulate", "--robot", "arm.urdf", "--method", "ctc_pd", "--duration", "0.3", "--out", "r"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "torque limit: the URDF's effort limits [inf, 2, 0.5] N m; none on j0" in proc.stdout
    run = fnftsm.Result.load(tmp_path / "r" / "run.npz")
    assert run.metadata["torque_limit_Nm"] == [None, 2.0, 0.5]  # strict JSON: no Infinity
    assert np.all(np.abs(run.tau[:, 1:]) <= [2.0, 0.5])
    assert np.max(np.abs(run.tau_cmd[:, 1:]) - [2.0, 0.5]) > 0  # the limits were reached, so they acted


def test_a_urdf_without_any_effort_limit_says_none_is_applied(tmp_path: Path) -> None:
    (tmp_path / "arm.urdf").write_text(_arm([0.0, 0.0]))
    proc = _cli(["simulate", "--robot", "arm.urdf", "--method", "ctc_pd", "--duration", "0.1", "--out", "r"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "torque limit: none (the URDF gives no effort limit on any joint" in proc.stdout


def test_a_torque_limit_of_inf_leaves_that_joint_free(two_link: fnftsm.RobotModel) -> None:
    from fnftsm.control import ComputedTorque
    from fnftsm.reference import PaperReference

    run = fnftsm.simulate(
        two_link, ComputedTorque(two_link, 1e-3), PaperReference(), duration=0.2, q0=[0, 1], v0=[3, 0],
        torque_limit=[np.inf, 5.0],
    )  # fmt: skip
    assert np.max(np.abs(run.tau[:, 1])) <= 5.0 < np.max(np.abs(run.tau_cmd[:, 1]))
    np.testing.assert_array_equal(run.tau[:, 0], run.tau_cmd[:, 0])
    assert run.metadata["torque_limit_Nm"] == [None, 5.0]
    with pytest.raises(fnftsm.errors.ParameterError, match="not NaN or -inf"):  # -inf and NaN stay refused
        fnftsm.simulate(
            two_link, ComputedTorque(two_link, 1e-3), PaperReference(), duration=0.01, torque_limit=[-np.inf, 5]
        )


def test_every_joint_out_of_its_limits_is_named_with_its_unit(two_link: fnftsm.RobotModel) -> None:
    from fnftsm.control import ComputedTorque

    ref = ConstantReference(np.array([7.0, -6.5]))  # both joints beyond their +-2 pi
    with pytest.warns(ReferenceLimitWarning, match=r"position limits of joint 'joint1' .* rad\); also 'joint2';"):
        fnftsm.simulate(two_link, ComputedTorque(two_link, 1e-3), ref, duration=0.01)


def test_a_reference_faster_than_the_velocity_limits_warns(kinova: fnftsm.RobotModel) -> None:
    """The Kinova's joints are rated 0.63-0.84 rad/s: 0.3 rad at 1 Hz asks for 1.9 rad/s."""
    from fnftsm.control import ComputedTorque

    home, _ = kinova.reference_posture()
    fast = SinusoidReference(home, 0.3, 1.0)
    with pytest.warns(ReferenceLimitWarning, match=r"velocity limits of joint .*\[-0.6283, 0.6283\] rad/s\)"):
        fnftsm.simulate(kinova, ComputedTorque(kinova, 1e-3), fast, duration=0.01)
    assert kinova.velocity_violation(fast.evaluate_many(np.linspace(0, 4, 101))[1])["joints"] == kinova.joint_names
    slow = SinusoidReference(home, 0.3, 0.25)  # 0.47 rad/s: inside
    assert kinova.velocity_violation(slow.evaluate_many(np.linspace(0, 4, 101))[1]) is None


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--confidence", "95"], "confidence = 95.0 must lie in (0, 1)"),
        (["--cvar-level", "0.9"], "--cvar-level 0.9 is the level of --aggregate cvar, but --aggregate is mean"),
    ],
)
def test_compare_refuses_bad_statistics_options_before_any_trial(tmp_path: Path, extra: list[str], needle: str) -> None:
    """Before: ``--confidence 95`` ran every trial, then failed (or, with one method, printed a 9500 % interval)."""
    for methods in ("ctc_pd", "ctc_pd,bl_smc"):
        args = ["compare", "--robots", "two_link", "--methods", methods, "--trials", "4", "--plants", "1"]
        proc = _cli([*args, "--heldout", "2", "--out", "cmp", *extra], tmp_path, timeout=60)
        assert proc.returncode == 2, proc.stderr[-2000:]
        lines = [x for x in proc.stderr.splitlines() if x.strip()]
        assert len(lines) == 1 and needle in lines[0], proc.stderr
        assert not (tmp_path / "cmp" / "trials.csv").exists() and not list(tmp_path.glob("cmp/*/trials.csv"))


def test_out_with_a_trailing_slash_is_a_directory(tmp_path: Path, two_link: fnftsm.RobotModel) -> None:
    """``--out new/`` for a directory that does not exist yet: the file goes inside it (before: ``new.html``)."""
    from fnftsm.control import ComputedTorque
    from fnftsm.reference import PaperReference

    (tmp_path / "r1").mkdir()
    run = fnftsm.simulate(two_link, ComputedTorque(two_link, 1e-3), PaperReference(), duration=0.2)
    run.save(tmp_path / "r1" / "run.npz")
    for args, written in (
        (["replay", "r1/run.npz", "--out", "replays/"], "replays/run.html"),
        (["report", "r1", "--out", "pages/"], "pages/report.html"),
    ):
        proc = _cli(args, tmp_path)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert (tmp_path / written).is_file() and not (tmp_path / (written.split("/")[0] + ".html")).exists()


def test_the_simulate_notes_say_what_was_chosen(tmp_path: Path) -> None:
    proc = _cli(["simulate", "--robot", "z1", "--method", "ctc_pd", "--duration", "0.05", "--out", "z"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    note = next(x for x in proc.stdout.splitlines() if x.startswith("reference: sinusoid"))
    assert "held still on joint2, joint3" in note  # the SRDF 'home' lies on their limits
    args = ["simulate", "--robot", "ur5", "--method", "ctc_pd", "--amplitude", "0", "--duration", "0.05", "--out", "u"]
    proc = _cli(args, tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "reference: sinusoid 0 rad at 0.25 Hz" in proc.stdout  # before: "0.3 rad" for a zero amplitude


def test_table1_out_writes_the_report_page_as_the_example_does(tmp_path: Path) -> None:
    proc = _cli(["table1", "--quick", "--no-realistic", "--mode", "sampled", "--workers", "1", "--out", "t1"], tmp_path)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]  # 1: the ranking did not hold in the quick run
    assert (tmp_path / "t1" / "report.html").is_file() and (tmp_path / "t1" / "table1.json").is_file()
    assert json.loads((tmp_path / "t1" / "table1.json").read_text())
    example = (ROOT / "examples" / "two_link.py").read_text()
    assert "run_table1_command(args)" in example and "report_directory" not in example.split("__main__")[1]


def test_an_unknown_robot_name_suggests_the_nearest() -> None:
    with pytest.raises(fnftsm.errors.RobotNotFoundError, match=r"Did you mean 'panda'\? Valid names: two_link"):
        fnftsm.load_robot("pandaa")


def test_the_also_list_names_each_other_joint_once(panda: fnftsm.RobotModel) -> None:
    """Joints out of their limits as often as each other: the warning names each one, the reported one once."""
    from fnftsm.control import ComputedTorque

    home, _ = panda.reference_posture()
    _, hi = panda.coordinate_limits()
    q = home.copy()
    q[5], q[6] = hi[5] + 0.1, hi[6] + 0.1
    with pytest.warns(ReferenceLimitWarning) as caught:
        fnftsm.simulate(panda, ComputedTorque(panda, 1e-3), ConstantReference(q), duration=0.01)
    text = str(caught[0].message)
    assert text.count("panda_joint6") == 1 and text.count("panda_joint7") == 1, text


def test_a_study_case_refuses_infinite_limits_before_running() -> None:
    """A study stores its case as JSON: inf would be accepted by simulate but break the JSON after every run."""
    import dataclasses

    from fnftsm.paper import paper_case

    case = paper_case("ctc_pd", mode="sampled", duration=0.2, dt=1e-3, metric_t0=0.1)
    with pytest.raises(fnftsm.errors.ParameterError, match=r"a study's limits are positive finite numbers"):
        dataclasses.replace(case, torque_limit=[np.inf, 5.0])
    with pytest.raises(fnftsm.errors.ParameterError, match=r"must be > 0 or inf \(no limit on that joint\), not NaN"):
        fnftsm.control.method1(fnftsm.load_robot("two_link", geometry=False), 1e-3, torque_limit=[np.nan, 5])
    ctrl = fnftsm.control.method1(fnftsm.load_robot("two_link", geometry=False), 1e-3, torque_limit=[np.inf, 5])
    assert ctrl.torque_limit is not None and np.isinf(ctrl.torque_limit[0])


def test_the_realistic_scenario_keeps_inside_the_velocity_limits() -> None:
    """Tiago's torso is rated 0.07 m/s: the scenario's sinusoid, like simulate's, is slowed on that joint."""
    from fnftsm.scenarios import get_scenario

    case = get_scenario("realistic").base_case("tiago", "ctc_pd")
    amp = case.reference["amplitude"]
    tiago = fnftsm.load_robot("tiago", geometry=False)
    assert amp[0] * 2 * np.pi * case.reference["frequency"] <= 0.9 * tiago.velocity_limit[0] + 1e-12

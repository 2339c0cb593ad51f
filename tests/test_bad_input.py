"""Bad input of issue 20 ("Trust"): every file read is a bounded regular file, every message one line.

The cases follow the issue's list: files that are not regular (FIFOs, devices, symlinks to them) or too
large, URDFs that crashed or broke the loader, arguments of the Python API that raised bare Python
errors, scenario fields of the wrong type, and the command line's messages (one line naming the value,
the rule and the fix, exit status 2). A case that used to block forever (a FIFO) is guarded by a
watchdog that opens the FIFO's other end after :data:`BLOCKED_AFTER` seconds, so a regression fails
instead of hanging the suite.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import resource
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fnftsm
import fnftsm.errors
from fnftsm.errors import InputFileError, PhysicalModelError, URDFError

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)}

#: Seconds after which a read of a FIFO counts as blocked (the watchdog then unblocks it).
BLOCKED_AFTER = 10.0

INERTIA = "ixx='0.01' iyy='0.01' izz='0.01' ixy='0' ixz='0' iyz='0'"


def chain_urdf(n: int, axis: str = "0 0 1", joint: str = "revolute", name: str = "j") -> str:
    """A URDF chain of ``n`` moving links (1 kg each) on joints of type ``joint`` about ``axis``."""
    parts = ["<robot name='chain'><link name='base'/>"]
    limit = "" if joint == "continuous" else "<limit lower='-1' upper='1' effort='10' velocity='1'/>"
    for i in range(n):
        parent = "base" if i == 0 else f"l{i - 1}"
        parts.append(
            f"<link name='l{i}'><inertial><origin xyz='0 0 0.1'/><mass value='1'/><inertia {INERTIA}/>"
            "</inertial></link>"
            f"<joint name='{name}{i}' type='{joint}'><parent link='{parent}'/><child link='l{i}'/>"
            f"<origin xyz='0 0 0.2'/><axis xyz='{axis}'/>{limit}</joint>"
        )
    parts.append("</robot>")
    return "".join(parts)


@contextlib.contextmanager
def fifo(path: Path) -> Iterator[Path]:
    """A FIFO at ``path``; after :data:`BLOCKED_AFTER` s a watchdog keeps opening its writing end (unblocking)."""
    os.mkfifo(path)
    done = threading.Event()

    def unblock() -> None:
        if done.wait(BLOCKED_AFTER):
            return
        while not done.wait(0.2):
            with contextlib.suppress(OSError):  # ENXIO while nobody has it open for reading
                os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))

    watchdog = threading.Thread(target=unblock, daemon=True)
    watchdog.start()
    try:
        yield path
    finally:
        done.set()
        watchdog.join()


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Raise TimeoutError in the main thread after ``seconds`` (an endless read of /dev/zero in a regression)."""

    def expire(signum: int, frame: Any) -> None:
        raise TimeoutError(f"still reading after {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _address_space() -> int:
    """This process's virtual memory size [bytes] (0 where /proc is missing)."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def refused_quickly(call: Callable[[], Any], match: str) -> InputFileError:
    """``call()`` raises InputFileError matching ``match`` before the watchdog had to unblock it."""
    start = time.monotonic()
    with deadline(3 * BLOCKED_AFTER), pytest.raises(InputFileError, match=match) as info:
        call()
    assert time.monotonic() - start < BLOCKED_AFTER / 2, "the read blocked until the watchdog opened the FIFO"
    assert "\n" not in str(info.value)
    return info.value


# ----------------------------------------------------------------------------- item 2: regular files only


def _readers(tmp: Path) -> dict[str, tuple[str, Callable[[Path], Any]]]:
    from fnftsm.control.registry import load_params
    from fnftsm.report import write_report
    from fnftsm.scenarios import load_scenario
    from fnftsm.studies import StudyResult

    return {
        "urdf": ("arm.urdf", lambda p: fnftsm.load_robot(p, geometry=False)),
        "scenario": ("s.toml", load_scenario),
        "params": ("best.json", load_params),
        "run": ("run.npz", fnftsm.Result.load),
        "study": ("study.json", StudyResult.from_json),
        "metrics": ("metrics.json", lambda p: write_report(p.parent, tmp / "report.html")),
        "best": ("best.json", lambda p: write_report(p.parent, tmp / "report.html")),
    }


def _beside(directory: Path, kind: str) -> None:
    """What a report directory needs besides the file under test (a run for its metrics.json)."""
    if kind == "metrics":
        t = np.arange(3) * 0.1
        fnftsm.Result.from_arrays(t, np.zeros((3, 2)), np.zeros((3, 2))).save(directory / "run.npz")


@pytest.mark.parametrize("kind", ["urdf", "scenario", "params", "run", "study", "metrics", "best"])
def test_a_fifo_is_refused_not_read(tmp_path: Path, kind: str) -> None:
    """A FIFO as URDF, scenario, --params, run.npz, study, metrics.json or best.json is refused at once, in one line."""
    name, read = _readers(tmp_path)[kind]
    d = tmp_path / "in"
    d.mkdir()
    _beside(d, kind)
    with fifo(d / name) as path:
        refused_quickly(lambda: read(path), "is a FIFO .*only from a regular file")


@pytest.mark.parametrize("kind", ["urdf", "run", "metrics"])
def test_a_symlink_to_a_device_is_refused(tmp_path: Path, kind: str) -> None:
    """A symlink to /dev/zero (read without bound before: 24 GB, then the OOM killer) is refused, naming the link."""
    name, read = _readers(tmp_path)[kind]
    d = tmp_path / "in"
    d.mkdir()
    _beside(d, kind)
    (d / name).symlink_to("/dev/zero")
    # a regression fails on this address-space limit (2 GiB more than now) instead of filling the machine
    limit = 2 * 2**30 + _address_space()
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (min(limit, hard) if hard > 0 else limit, hard))
    try:
        err = refused_quickly(lambda: read(d / name), r"is a character device \(through a symlink\)")
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
    assert name in str(err)


def test_reads_are_bounded_by_a_stated_limit(tmp_path: Path) -> None:
    """A text input over MAX_TEXT_BYTES and a URDF over MAX_URDF_BYTES are refused by size, before parsing."""
    from fnftsm import _io
    from fnftsm.dynamics import urdf
    from fnftsm.scenarios import load_scenario

    big = tmp_path / "s.json"
    with open(big, "wb") as fh:
        fh.truncate(_io.MAX_TEXT_BYTES + 1)  # sparse: no disk used
    with pytest.raises(InputFileError, match=r"holds 64 MiB, more than the 64 MiB fnftsm reads for a scenario file"):
        load_scenario(big)
    arm = tmp_path / "arm.urdf"
    with open(arm, "wb") as fh:
        fh.truncate(urdf.MAX_URDF_BYTES + 1)
    with pytest.raises(InputFileError, match="URDFs of at most 64 MiB"):
        fnftsm.load_robot(arm, geometry=False)


def test_read_input_refuses_a_file_that_grows_past_its_limit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The limit holds on the bytes read, not only on the size seen when the file was opened."""
    from fnftsm import _io

    path = tmp_path / "x.json"
    path.write_bytes(b"1" * 100)
    real = os.fstat

    def shrunk(fd: int) -> os.stat_result:  # the size as it was before the file grew
        st = real(fd)
        return os.stat_result((st.st_mode, *st[1:6], 10, *st[7:]))

    monkeypatch.setattr(_io.os, "fstat", shrunk)
    with pytest.raises(InputFileError, match="grew past"):
        _io.read_input(path, "test file", limit=50)


# ----------------------------------------------------------------------------- URDFs


def test_a_urdf_of_5000_links_is_refused_before_parsing(tmp_path: Path) -> None:
    """A 5,000-link chain (a segmentation fault inside urdfdom before) is one URDFError, in a child process."""
    path = tmp_path / "chain.urdf"
    path.write_text(chain_urdf(5000))
    code = (
        "import fnftsm, sys\n"
        "try:\n    fnftsm.load_robot(sys.argv[1], geometry=False)\nexcept fnftsm.FnftsmError as e:\n    print(e)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True, text=True, env=ENV, timeout=120, check=False
    )
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr[-500:]}"
    assert "it has 5001 <link> elements, more than the 1000 fnftsm loads" in proc.stdout


def test_link_count_spans_block_boundaries(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Links cut by a block boundary are counted once (each block keeps the previous one's tail)."""
    from fnftsm.dynamics import urdf

    monkeypatch.setattr(urdf, "BLOCK", 7)
    monkeypatch.setattr(urdf, "MAX_URDF_LINKS", 2)
    path = tmp_path / "a.urdf"
    path.write_text("<robot>" + "<link name='a'/>" * 2 + "</robot>")
    urdf.scan_urdf(path)
    path.write_text("<robot>" + "<link name='a'/>" * 3 + "</robot>")
    with pytest.raises(URDFError, match="it has 3 <link> elements"):
        urdf.scan_urdf(path)


@pytest.mark.parametrize("axis", ["0 -1 0", "0 0 -1", "1 1 0"])
def test_continuous_joints_about_any_axis_load_and_run(tmp_path: Path, axis: str) -> None:
    """Continuous joints about 0 -1 0, 0 0 -1 and 1 1 0 (an AttributeError in the validity check) load and run."""
    path = tmp_path / "c.urdf"
    path.write_text(chain_urdf(2, axis, "continuous"))
    robot = fnftsm.load_robot(path, geometry=False)
    assert (robot.nq, robot.nv) == (4, 2)
    from fnftsm.control.registry import get_controller
    from fnftsm.reference import SinusoidReference

    ctrl = get_controller("ctc_pd").build(robot, 1e-3)
    run = fnftsm.simulate(robot, ctrl, SinusoidReference(np.zeros(2), 0.1, 0.5), duration=0.05)
    assert run.metadata["status"] == "complete" and np.all(np.isfinite(run.q))


def test_a_zero_axis_is_still_refused(tmp_path: Path) -> None:
    """The axis check still refuses a zero axis, for continuous joints too (read from the motion subspace)."""
    path = tmp_path / "c.urdf"
    path.write_text(chain_urdf(2, "0 0 0", "continuous"))
    with pytest.raises(PhysicalModelError, match=r"joint 'j0' has axis \[0.0, 0.0, 0.0\]"):
        fnftsm.load_robot(path, geometry=False)


# ----------------------------------------------------------------------------- the Python API


def _api_cases(robot: fnftsm.RobotModel) -> dict[str, tuple[Callable[[], Any], str]]:
    from fnftsm.control import method1
    from fnftsm.disturbance import ConstantDisturbance, FunctionDisturbance, SinusoidalDisturbance
    from fnftsm.reference import PaperReference

    def run(**kw: Any) -> Any:
        args = {"controller": method1(robot, 1e-3), "reference": PaperReference(), "duration": 0.01, **kw}
        return fnftsm.simulate(robot, args.pop("controller"), args.pop("reference"), **args)

    return {
        "controller=None": (lambda: run(controller=None), r"controller = None \(NoneType\) is not a fnftsm controller"),
        "reference=None": (lambda: run(reference=None), r"reference = None \(NoneType\) is not a fnftsm\.reference"),
        "q0='0 1'": (lambda: run(q0="0 1"), r"q0 = '0 1' is a string; pass numbers"),
        "q0=['a', 1]": (lambda: run(q0=["a", 1]), r"q0 = \['a', 1\] must be a number or a sequence of numbers"),
        "disturbance f(t)": (
            lambda: run(disturbance=lambda t: 0.0),
            r"disturbance .*\(t\) cannot be called as f\(t, q, v\)",
        ),
        "FunctionDisturbance f(t)": (
            lambda: FunctionDisturbance(lambda t: 0.0, nv=2),
            r"cannot be called as f\(t, q, v\).*def f\(t, q, v\)",
        ),
        "SinusoidalDisturbance(-1)": (
            lambda: SinusoidalDisturbance(-1),
            r"SinusoidalDisturbance nv = -1 must be a whole number >= 1",
        ),
        "ConstantDisturbance(t_on=nan)": (
            lambda: ConstantDisturbance(2, 1.0, t_on=float("nan")),
            r"ConstantDisturbance t_on = nan \[s\] must be finite",
        ),
        "ConstantDisturbance(t_on='1')": (
            lambda: ConstantDisturbance(2, 1.0, t_on="1"),  # type: ignore[arg-type]
            r"t_on = '1' must be a number",
        ),
    }


API_CASES = [
    "controller=None",
    "reference=None",
    "q0='0 1'",
    "q0=['a', 1]",
    "disturbance f(t)",
    "FunctionDisturbance f(t)",
    "SinusoidalDisturbance(-1)",
    "ConstantDisturbance(t_on=nan)",
    "ConstantDisturbance(t_on='1')",
]


@pytest.mark.parametrize("case", API_CASES)
def test_python_api_errors_name_the_value(two_link: fnftsm.RobotModel, case: str) -> None:
    """Each argument of the issue's list raises one ParameterError naming the value and the fix (no bare errors)."""
    call, match = _api_cases(two_link)[case]
    with pytest.raises(fnftsm.errors.ParameterError, match=match) as info:
        call()
    assert "\n" not in str(info.value)


def test_a_disturbance_of_t_q_v_still_runs(two_link: fnftsm.RobotModel) -> None:
    """The signature check lets f(t, q, v), f(t, *args) and Disturbance objects through."""
    from fnftsm.control import method1
    from fnftsm.disturbance import SinusoidalDisturbance
    from fnftsm.reference import PaperReference

    for dist in (lambda t, q, v: np.ones(2), lambda t, *rest: np.zeros(2), SinusoidalDisturbance(2, 1.0)):
        run = fnftsm.simulate(two_link, method1(two_link, 1e-3), PaperReference(), duration=0.01, disturbance=dist)
        assert run.metadata["status"] == "complete"


# ----------------------------------------------------------------------------- scenarios


SCENARIO_CASES = {
    "metric_t0 = 'a'": ('base = "realistic"\nmetric_t0 = "a"\n', r"metric_t0 = 'a' must be a finite number >= 0"),
    "robots = 5": ('base = "realistic"\nrobots = 5\n', r"robots = 5 must be a list of robot names"),
    "options = 'x'": ('base = "realistic"\noptions = "x"\n', r"options = 'x' must be a table of simulate keywords"),
    "duration = true": ('base = "realistic"\nduration = true\n', r"duration = True must be a positive number"),
    "torque_limit = 'abc'": ('base = "realistic"\ntorque_limit = "abc"\n', r"torque_limit = 'abc' must be \"urdf\""),
    "disturbance = 3": ("disturbance = 3\n", r"disturbance = 3 must be a table"),
    "name = 5": ("name = 5\n", r"scenario name = 5 must be a non-empty string"),
}


@pytest.mark.parametrize("case", list(SCENARIO_CASES))
def test_scenario_fields_of_the_wrong_type(tmp_path: Path, case: str) -> None:
    """Scenario fields of the wrong type are one ParameterError naming the field and the value (not a TypeError)."""
    from fnftsm.scenarios import load_scenario

    text, match = SCENARIO_CASES[case]
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(fnftsm.errors.ParameterError, match=match):
        load_scenario(path)


def test_a_scenario_robot_given_as_one_name_is_one_robot(tmp_path: Path) -> None:
    """Robots = "two_link" is the robot two_link (it was split into the letters t, w, o, ...)."""
    from fnftsm.scenarios import load_scenario

    path = tmp_path / "s.toml"
    path.write_text('base = "realistic"\nrobots = "two_link"\n')
    scenario = load_scenario(path)
    assert scenario.robots == ("two_link",)
    scenario.check_robot("two_link")


def test_a_scenario_on_a_base_describes_its_own_fields(tmp_path: Path) -> None:
    """Base = "realistic" with its own duration and window says so (it kept "10 s, metrics after 2 s")."""
    from fnftsm.scenarios import SCENARIOS, load_scenario

    path = tmp_path / "short.toml"
    path.write_text('base = "realistic"\nduration = 3.0\nmetric_t0 = 1.0\n')
    scenario = load_scenario(path)
    assert scenario.description.endswith("3 s, metrics after 1 s"), scenario.description
    assert "10 s" not in scenario.description
    assert SCENARIOS["realistic"].description.endswith("10 s, metrics after 2 s")
    path.write_text('base = "realistic"\nduration = 3.0\nmetric_t0 = 1.0\ndescription = "mine"\n')
    assert load_scenario(path).description == "mine"


# ----------------------------------------------------------------------------- metrics window


def test_a_metrics_window_of_one_sample_warns_with_the_numbers() -> None:
    """RMSE "after 2 s" of a 2 s run is one sample (it equals the max error): a MetricWindowWarning says so."""
    from fnftsm import metrics
    from fnftsm.errors import MetricWindowWarning

    t = np.arange(2001) * 1e-3
    e = np.column_stack([np.linspace(1.0, 0.0, t.size), np.zeros(t.size)])
    run = fnftsm.Result.from_arrays(t, np.zeros((t.size, 2)), np.zeros((t.size, 2)), e=e)
    with pytest.warns(MetricWindowWarning, match=r"after t0 = 2 s holds 1 of the run's 2001 samples.*fewer than 20"):
        metrics.rmse(run, 2.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        metrics.summary(run, t0=2.0)
    assert [issubclass(w.category, MetricWindowWarning) for w in caught] == [True], "one warning per summary"
    with warnings.catch_warnings():
        warnings.simplefilter("error", MetricWindowWarning)
        metrics.rmse(run, metrics.default_metric_t0(2.0))  # the second half: 1001 samples


def test_default_metric_t0_keeps_a_window() -> None:
    """2 s for runs of 2.5 s or more (the paper's), half of shorter ones (min(2, duration) left one sample)."""
    from fnftsm.metrics import default_metric_t0

    assert [default_metric_t0(d) for d in (10.0, 2.5, 2.0, 1.0, 0.2)] == [2.0, 2.0, 1.0, 0.5, 0.1]


def test_a_heavy_link_is_named_not_the_light_joint_below_it(tmp_path: Path) -> None:
    """A 1e300 kg link is named with its joint (the message blamed the light joint j3 below it)."""
    links = [("l1", "1"), ("l2", "1e300"), ("l3", "1")]
    parts = ["<robot name='h'><link name='base'/>"]
    for i, (link, mass) in enumerate(links):
        parent = "base" if i == 0 else links[i - 1][0]
        parts.append(
            f"<link name='{link}'><inertial><origin xyz='0 0 0.1'/><mass value='{mass}'/><inertia {INERTIA}/>"
            f"</inertial></link><joint name='j{i + 1}' type='revolute'><parent link='{parent}'/><child link='{link}'/>"
            "<origin xyz='0 0 0.2'/><axis xyz='0 1 0'/><limit lower='-1' upper='1' effort='10' velocity='1'/></joint>"
        )
    path = tmp_path / "heavy.urdf"
    path.write_text("".join(parts) + "</robot>")
    with pytest.raises(PhysicalModelError, match=r"moved by joint 'j2' \(links \['l2'\]\) has mass 1e\+300 kg") as info:
        fnftsm.load_robot(path, geometry=False)
    assert "'j3'" not in str(info.value)


# ----------------------------------------------------------------------------- item 1: outputs stay inside --out


@pytest.mark.parametrize(
    ("text", "stem"),
    [("ur5", "ur5"), ("../victim.urdf", "victim-"), ("/etc/passwd", "passwd-"), ("..", "_-"), ("a b/../c.urdf", "c-")],
)
def test_safe_name_is_one_component_inside_the_directory(tmp_path: Path, text: str, stem: str) -> None:
    """A user string becomes one safe path component; the confined path never leaves the directory."""
    from fnftsm._io import confined, safe_name

    name = safe_name(text)
    assert name == text if stem == text else name.startswith(stem)
    assert "/" not in name and not name.startswith(".")
    path = confined(tmp_path, text, "method1")
    assert path.resolve().is_relative_to(tmp_path.resolve())
    assert safe_name("a/arm.urdf") != safe_name("b/arm.urdf")


def test_a_symlink_inside_out_cannot_lead_outside(tmp_path: Path) -> None:
    """confined() refuses a path whose resolution leaves the directory (a symlink planted inside it)."""
    from fnftsm._io import confined
    from fnftsm.errors import OutputError

    out = tmp_path / "out"
    out.mkdir()
    (out / "ur5").symlink_to(tmp_path)
    with pytest.raises(OutputError, match="outside the output directory"):
        confined(out, "ur5", "method1")


SHORT = 'base = "realistic"\nduration = 0.2\nmetric_t0 = 0.1\n'


@pytest.mark.slow
@pytest.mark.parametrize("form", ["relative", "absolute"])
def test_compare_writes_nothing_outside_out_whatever_the_robot_string(tmp_path: Path, form: str) -> None:
    """The compare command given --robots ../victim.urdf (or an absolute path) writes its files inside --out."""
    work = tmp_path / "work"
    work.mkdir()
    (tmp_path / "victim.urdf").write_text(chain_urdf(2))
    (work / "short.toml").write_text(SHORT)
    robot = "../victim.urdf" if form == "relative" else str(tmp_path / "victim.urdf")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    argv = ["compare", "--robots", robot, "--methods", "ctc_pd", "--trials", "2", "--plants", "1", "--heldout", "2"]
    argv += ["--scenario", "short.toml", "--no-progress", "--out", "out"]
    proc = subprocess.run(
        [sys.executable, "-m", "fnftsm", *argv], cwd=work, env=ENV, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    new = [p for p in after if p not in before]
    outside = [p for p in new if not Path(p).is_relative_to(Path("work") / "out")]
    assert outside == [], outside
    assert any(p.name == "heldout.json" for p in new) and any(p.name == "compare.json" for p in new)


# ----------------------------------------------------------------------------- item 9: --params of another robot


def _best_json(path: Path, robot: str, method: str = "ctc_pd") -> Path:
    path.write_text(json.dumps({"robot": robot, "method": method, "params": {"kp": 100.0}}))
    return path


def test_params_tuned_on_another_robot_are_refused(tmp_path: Path) -> None:
    """A best.json tuned on ur5 is refused for two_link in one line naming both and the way to use it anyway."""
    from fnftsm.control.registry import load_params

    best = _best_json(tmp_path / "best.json", "ur5")
    with pytest.raises(fnftsm.errors.ParameterError, match=r"tuned on robot 'ur5', not 'two_link'.*copy its 'params'"):
        load_params(best, "ctc_pd", "two_link")
    assert load_params(best, "ctc_pd", "ur5") == {"kp": 100.0}
    (tmp_path / "plain.json").write_text('{"kp": 100.0}')
    assert load_params(tmp_path / "plain.json", "ctc_pd", "two_link") == {"kp": 100.0}  # the explicit override
    with pytest.raises(fnftsm.errors.ParameterError, match="tuned on robot 'ur5'"):
        from fnftsm.studies import Case

        Case(controller="ctc_pd", robot="two_link", params=str(best))


# ----------------------------------------------------------------------------- item 11: physical references


def test_a_reference_outside_the_position_limits_warns(panda: fnftsm.RobotModel) -> None:
    """The README's old Panda reference (0.3 rad about zero) leaves joint 4's limits: a ReferenceLimitWarning."""
    from fnftsm.control.registry import get_controller
    from fnftsm.errors import ReferenceLimitWarning
    from fnftsm.reference import SinusoidReference

    with pytest.warns(ReferenceLimitWarning, match=r"joint 'panda_joint4' \(\[-3.072, -0.0698\] rad\) for 100 %"):
        fnftsm.simulate(
            panda, get_controller("ctc_pd").build(panda, 1e-3), SinusoidReference(np.zeros(7), 0.3, 0.25), duration=0.01
        )


def test_the_reference_posture_is_inside_the_limits(panda: fnftsm.RobotModel, two_link: fnftsm.RobotModel) -> None:
    """Panda: its SRDF posture 'default'; the paper's arm: zero; a sinusoid about it keeps inside the limits."""
    from fnftsm.reference import amplitude_within

    home, source = panda.reference_posture()
    assert source == "the SRDF posture 'default'"
    np.testing.assert_allclose(home, [0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
    lo, hi = panda.coordinate_limits()
    amp = amplitude_within(home, lo, hi, 0.3)
    assert np.all(home - amp >= lo) and np.all(home + amp <= hi) and amp.max() == 0.3
    assert two_link.reference_posture()[1] == "the zero posture"


# ----------------------------------------------------------------------------- the command line


def cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the CLI in this process: (exit status, stdout, the stderr lines without progress bars)."""
    from fnftsm.cli import main

    try:
        status = main(argv)
    except SystemExit as exc:  # argparse
        status = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return status, out, err


def one_error_line(err: str) -> str:
    """The single ``error: ...`` line of a refused command (no traceback, no usage block, no PosixPath)."""
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "Traceback" not in err and "PosixPath" not in err, err
    return lines[0]


def _cli_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    _best_json(tmp / "ur5_best.json", "ur5")
    _best_json(tmp / "m1_best.json", "two_link", method="method1")
    (tmp / "short.toml").write_text(SHORT)
    (tmp / "huge.toml").write_text('base = "realistic"\nduration = 1e7\nmetric_t0 = 0.1\n')
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    optuna.create_study(storage=f"sqlite:///{tmp / 'ro.db'}", study_name="other")
    tune = ["tune", "--robot", "two_link", "--method", "ctc_pd", "--trials", "2", "--plants", "1", "--heldout", "1"]
    tune += ["--no-progress"]
    out = ["--out", str(tmp / "o")]
    return {
        "--torque-limit abc": (
            ["simulate", "--torque-limit", "abc", *out],
            r"'abc' is none of: none .*urdf .*limits \[N m\]",
        ),
        "unknown command": (["bogus"], r"error: python -m fnftsm: argument COMMAND: invalid choice: 'bogus'.*--help"),
        "--params abc": (["simulate", "--params", str(tmp / "abc"), *out], r"parameter file '.*abc' does not exist"),
        "--params of ur5": (
            ["simulate", "--method", "ctc_pd", "--params", str(tmp / "ur5_best.json"), *out],
            r"tuned on robot 'ur5', not 'two_link'",
        ),
        "--params of method1": (
            ["simulate", "--method", "ctc_pd", "--params", str(tmp / "m1_best.json"), *out],
            r"'.*m1_best.json' holds parameters tuned for 'method1'",
        ),
        "--log-dt in sampled mode": (["simulate", "--log-dt", "0.01", *out], r"--log-dt 0.01 sets the logging period"),
        "compare --robots ''": (
            ["compare", "--robots", "", "--methods", "ctc_pd", "--trials", "1", *out],
            r"robots = \[\] must name at least one",
        ),
        "--constraint rmse<=nan": (
            [*tune, "--scenario", str(tmp / "short.toml"), "--constraint", "rmse<=nan", *out],
            r"bound 'nan' must be a finite number",
        ),
        "read-only storage": (
            [
                *tune,
                "--scenario",
                str(tmp / "short.toml"),
                "--storage",
                f"sqlite:///file:{tmp / 'ro.db'}?mode=ro&uri=true",
                *out,
            ],
            r"failed \(OperationalError: attempt to write a readonly database\)",
        ),
        "every trial refused": (
            [*tune, "--scenario", str(tmp / "huge.toml"), *out],
            r"2 of 2 trials were refused with: ResourceLimitError: a sampled run of 10,000,000,001 samples",
        ),
        "floating base": (["simulate", "--robot", "anymal", *out], r"`python -m fnftsm robots` lists them"),
        "sinusoid options on the paper reference": (
            ["simulate", "--amplitude", "nan", "--duration", "0.01", *out],
            r"--amplitude nan shape the sinusoid reference, which --reference paper does not use: drop them",
        ),
        "negative amplitude": (
            ["simulate", "--robot", "ur5", "--amplitude", "-1", "--duration", "0.01", *out],
            r"--amplitude -1 must be a finite number >= 0",
        ),
        "zero frequency": (
            ["simulate", "--robot", "ur5", "--frequency", "0", "--duration", "0.01", *out],
            r"--frequency 0 must be a finite number > 0 \[Hz\]",
        ),
        "replay of a missing run": (["replay", str(tmp / "none.npz"), "--out", str(tmp / "r.html")], r"no result file"),
        "report of nothing": (["report", str(tmp), "--out", str(tmp / "r.html")], r"^error: '.*' holds nothing"),
    }


CLI_CASES = [
    "--torque-limit abc",
    "unknown command",
    "--params abc",
    "--params of ur5",
    "--params of method1",
    "--log-dt in sampled mode",
    "compare --robots ''",
    "--constraint rmse<=nan",
    "read-only storage",
    "every trial refused",
    "floating base",
    "sinusoid options on the paper reference",
    "negative amplitude",
    "zero frequency",
    "replay of a missing run",
    "report of nothing",
]


@pytest.mark.parametrize("case", CLI_CASES)
def test_cli_errors_are_one_line_with_one_prefix(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    """Each bad input of the issue's list is one 'error: ' line naming the value, the rule and the fix; exit 2."""
    argv, match = _cli_cases(tmp_path)[case]  # optuna is in the [test] extra: a missing one fails, never skips
    status, _, err = cli(argv, capsys)
    line = one_error_line(err)
    assert status == 2, (status, err)
    assert re.search(match, line), line


def test_cli_version_and_log_dt(capsys: pytest.CaptureFixture[str]) -> None:
    """--version prints the version; --log-dt, which the continuous memory message suggests, is an option."""
    from fnftsm import __version__
    from fnftsm.cli import build_parser

    status, out, _ = cli(["--version"], capsys)
    assert status == 0 and out.strip() == f"fnftsm {__version__}"
    args = build_parser("simulate").parse_args(["simulate", "--mode", "continuous", "--log-dt", "0.01", "--out", "x"])
    assert args.log_dt == 0.01
    from fnftsm.errors import ResourceLimitError
    from fnftsm.simulation.checks import check_run

    robot = fnftsm.load_robot("two_link")
    with pytest.raises(ResourceLimitError, match="--log-dt"):
        check_run(
            plant=robot, controller=None, disturbance=None, duration=1e7, mode="continuous", dt=None, substeps=1,
            delay=0, log_dt=None, rtol=1e-6, atol=1e-8, max_speed=1e3, time_scale=False,
        )  # fmt: skip


def test_simulate_records_its_params_file_and_a_short_window(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--params is recorded (path and SHA-256) in the run; a 1 s run is measured after 0.5 s, and says so."""
    import hashlib

    params = tmp_path / "p.json"
    params.write_text('{"kp": 100.0}')
    out = tmp_path / "o"
    status, stdout, err = cli(
        ["simulate", "--method", "ctc_pd", "--params", str(params), "--duration", "1", "--out", str(out)], capsys
    )
    assert status == 0, err
    run = fnftsm.Result.load(out / "run.npz")
    assert run.metadata["params_file"] == {
        "path": str(params.resolve()),
        "sha256": hashlib.sha256(params.read_bytes()).hexdigest(),
    }
    assert "metrics after 0.5 s, the second half of the run" in stdout.splitlines()[1]  # after the JSON line
    assert "rmse_after_0.5s_rad" in json.loads((out / "metrics.json").read_text())


@pytest.mark.slow
def test_the_readme_panda_example_is_physical(tmp_path: Path) -> None:
    """The README's Panda command tracks inside the URDF's position limits with its effort limits applied."""
    readme = (ROOT / "README.md").read_text()
    command = next(line.split("#")[0].split() for line in readme.splitlines() if "--robot panda" in line)
    assert command[:3] == ["python", "-m", "fnftsm"]
    proc = subprocess.run(
        [sys.executable, *command[1:], "--no-progress"],
        cwd=tmp_path,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ReferenceLimitWarning" not in proc.stderr
    out = tmp_path / command[command.index("--out") + 1]
    run = fnftsm.Result.load(out / "run.npz")
    panda = fnftsm.load_robot("panda", geometry=False)
    assert panda.limit_violation(run.q_ref) is None
    assert panda.limit_violation(np.array([panda.coordinates(q) for q in run.q])) is None
    assert np.all(np.abs(run.tau) <= panda.effort_limit + 1e-9)  # peak 733 N m against 87 before
    np.testing.assert_array_equal(run.metadata["torque_limit_Nm"], panda.effort_limit)  # applied by default


# ----------------------------------------------------------------------------- the attack review's cases


def _attack_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    """CLI inputs the attack review found unbounded, silently accepted or ending in a traceback."""
    (tmp / "short.toml").write_text(SHORT)
    fnftsm.simulate(
        fnftsm.load_robot("two_link"),
        fnftsm.control.method1(fnftsm.load_robot("two_link"), 1e-3),
        fnftsm.reference.PaperReference(),
        duration=0.05,
    ).save(tmp / "run.npz")
    (tmp / "unstable.json").write_text('{"kp": 1e300, "allow_unstable": "no"}')
    (tmp / "bool.json").write_text('{"kp": true}')
    swapped = chain_urdf(1).replace("lower='-1' upper='1'", "lower='1' upper='-1'")
    (tmp / "swapped.urdf").write_text(swapped)
    out = ["--out", str(tmp / "o")]

    def tune(trials: str = "1", plants: str = "1", heldout: str = "1") -> list[str]:
        return [
            *("tune", "--robot", "two_link", "--method", "ctc_pd", "--scenario", str(tmp / "short.toml")),
            *("--trials", trials, "--plants", plants, "--heldout", heldout, "--no-progress", "--out", str(tmp / "t")),
        ]

    return {
        "tune --heldout 1e8": (tune(heldout="100000000"), r"heldout = 100,000,000 held-out cases is over"),
        "tune --plants 1e8": (tune(plants="100000000"), r"plants = 100,000,000 cases per trial is over"),
        "tune --trials 1e10": (tune(trials="10000000000"), r"trials = 10,000,000,000 finished trials is over"),
        "compare --heldout 1e8": (
            ["compare", "--robots", "two_link", "--methods", "ctc_pd", "--trials", "1", "--heldout", "100000000", *out],
            r"heldout = 100,000,000 held-out cases is over the bound of 100,000",
        ),
        "replay --force at 1e9 fps": (
            ["replay", str(tmp / "run.npz"), "--fps", "1e9", "--force", "--out", str(tmp / "r.html")],
            r"a forced replay .* would need about .* over the limit",
        ),
        "--live-seconds 1e300": (
            ["replay", str(tmp / "run.npz"), "--live", "--live-seconds", "1e300"],
            r"--live-seconds 1e\+300 must be a number of seconds in \(0, 86400\]",
        ),
        "--live-seconds nan": (["replay", str(tmp / "run.npz"), "--live", "--live-seconds", "nan"], r"nan must be"),
        "--out ''": (["simulate", "--duration", "0.2", "--out", ""], r"argument --out: '' is empty"),
        "replay --out ''": (["replay", str(tmp / "run.npz"), "--out", ""], r"argument --out/-o: '' is empty"),
        "allow_unstable 'no'": (
            ["simulate", "--method", "ctc_pd", "--params", str(tmp / "unstable.json"), *out],
            r"allow_unstable = 'no' must be True or False",
        ),
        "kp true": (
            ["simulate", "--method", "ctc_pd", "--params", str(tmp / "bool.json"), *out],
            r"kp = True is a bool",
        ),
        "swapped limits": (
            ["simulate", "--robot", str(tmp / "swapped.urdf"), *out],
            r"joint 'j0' has lower limit 1 > upper limit -1; swap them",
        ),
    }


@pytest.mark.parametrize(
    "case",
    [
        "tune --heldout 1e8",
        "tune --plants 1e8",
        "tune --trials 1e10",
        "compare --heldout 1e8",
        "replay --force at 1e9 fps",
        "--live-seconds 1e300",
        "--live-seconds nan",
        "--out ''",
        "replay --out ''",
        "allow_unstable 'no'",
        "kp true",
        "swapped limits",
    ],
)
def test_attack_inputs_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    """Each input the attack review found is one 'error: ' line, exit 2, before any work.

    Counts past their bound, a forced replay past memory, bad --live-seconds, an empty --out, truthy strings
    for switches, bools for gains and swapped URDF limits (the counts used to fill 6 GB deaf to Ctrl-C, the
    replay and 1e300 s ended in tracebacks, the rest ran).
    """
    argv, match = _attack_cases(tmp_path)[case]
    capsys.readouterr()
    start = time.perf_counter()
    status, _, err = cli(argv, capsys)
    line = one_error_line(err)
    assert status == 2, (status, err)
    assert re.search(match, line), line
    assert time.perf_counter() - start < 60, "refused before the work, not after it"
    assert not (tmp_path / "o" / "run.npz").exists()


def test_seed_lists_are_bounded_at_their_source() -> None:
    """scenario_seeds and sample_seeds refuse a count past MAX_CASES at once (they used to loop, deaf to Ctrl-C)."""
    from fnftsm._limits import MAX_CASES
    from fnftsm.scenarios import scenario_seeds
    from fnftsm.studies import sample_seeds

    for call in (lambda: scenario_seeds(0, 10**8, "heldout"), lambda: sample_seeds(0, 10**8)):
        with pytest.raises(fnftsm.errors.ParameterError, match=rf"n = 100,000,000 .* bound of {MAX_CASES:,}"):
            call()
    assert len(scenario_seeds(0, 3)) == 3


def test_a_diverged_run_prints_no_numpy_overflow(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A run that diverges to torques past 1e154 writes finite RMS metrics and no numpy RuntimeWarning lines.

    ``sqrt(mean(tau * tau))`` overflowed: the user read two 'RuntimeWarning: overflow encountered in multiply'
    lines with numpy's source, and metrics.json an RMS of inf for a finite torque.
    """
    out = tmp_path / "o"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        status, _, err = cli(["simulate", "--duration", "0.2", "--disturbance", "1e30", "--out", str(out)], capsys)
    assert status == 3, err
    assert "RuntimeWarning" not in err and "overflow" not in err, err
    rms = json.loads((out / "metrics.json").read_text())["torque_rms_Nm"]
    assert all(isinstance(x, float) and np.isfinite(x) and x > 1e154 for x in rms), rms

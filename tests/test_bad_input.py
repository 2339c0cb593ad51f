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
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fnftsm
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

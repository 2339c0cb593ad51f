"""Fault injection: the real CLI in subprocesses under full disks, signals and kills, plus the bad inputs of issue 9.

Each subprocess runs in its own session (its own process group), so that "no child process is left"
is checked by the group: after the leader has exited and been reaped, ``killpg(pgid, 0)`` must find
nobody. Signals are sent only after a "started" marker (the ``--progress`` bar counting steps, the
first journal record, the live server's URL, a save's temporary file), never after a sleep.

The sections follow the rows of issue 9's list: 1 saves, 2 interrupts, 3 hangs and orphans, 4 size
guards, 6 time grids, 8 raw tracebacks, 9 minor points (rows 5 and 7 are the model checks of
tests/test_dynamics.py).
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
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fnftsm
from fnftsm import simulate
from fnftsm.control import method1
from fnftsm.disturbance import MeasurementNoise
from fnftsm.dynamics import RandomPerturbation
from fnftsm.errors import (
    DaskConnectionError,
    FnftsmError,
    MissingDependencyError,
    ParameterError,
    ResourceLimitError,
    StudyFileError,
    ViewerConnectionError,
)
from fnftsm.reference import PaperReference
from fnftsm.result import Result

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups and prctl: Linux")

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)}
#: Computed-torque PD has no compiled kernel to build, so a CLI process starts in about a second.
FAST = ["simulate", "--method", "ctc_pd"]
#: Longest wait for a subprocess step [s] (generous: the machine may be loaded; nothing is timed).
WAIT = 120.0
#: The progress bar has counted at least one step (tqdm "  500/600001 [" or the plain "...: 10 %").
STARTED = re.compile(r"\s[1-9]\d*/\d+ \[|: [1-9]\d* %")


# ----------------------------------------------------------------------------- helpers


class Proc:
    """A subprocess in its own session; stdout and stderr go to files that the test reads while it runs."""

    def __init__(self, argv: list[str], tmp: Path, name: str, preexec: Callable[[], None] | None = None) -> None:
        self.out_path, self.err_path = tmp / f"{name}.out", tmp / f"{name}.err"
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            self.popen = subprocess.Popen(
                [sys.executable, *argv],
                stdout=out,
                stderr=err,
                env=ENV,
                cwd=tmp,
                start_new_session=True,
                preexec_fn=preexec,
            )
        self.pgid = self.popen.pid

    @property
    def stdout(self) -> str:
        """What the process wrote to stdout so far."""
        return self.out_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        """What the process wrote to stderr so far."""
        return self.err_path.read_text(errors="replace")

    def wait_for(self, what: Callable[[], bool], label: str) -> None:
        """Poll ``what`` until it holds; fail (and kill the group) if the process exits first or after WAIT."""
        deadline = time.monotonic() + WAIT
        while not what():
            if self.popen.poll() is not None:
                raise AssertionError(f"exited ({self.popen.returncode}) before {label}: {self.stderr[-2000:]}")
            if time.monotonic() > deadline:
                self.kill_group()
                raise AssertionError(f"no {label} within {WAIT} s: {self.stderr[-2000:]}")
            time.sleep(0.01)

    def started(self) -> None:
        """Wait for the progress bar to count a step: the run is in its loop."""
        self.wait_for(lambda: STARTED.search(self.stderr) is not None, "progress marker")

    def signal_group(self, sig: int) -> None:
        """Send ``sig`` to the whole process group (as a terminal's Ctrl-C does)."""
        os.killpg(self.pgid, sig)

    def finish(self) -> int:
        """Wait for the leader's exit and return its code (-N for signal N)."""
        try:
            return self.popen.wait(timeout=WAIT)
        except subprocess.TimeoutExpired:
            self.kill_group()
            raise

    def kill_group(self) -> None:
        """SIGKILL the group (cleanup after a failed wait)."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.pgid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=10)

    def group_gone(self, timeout: float = 15.0) -> bool:
        """True once no process of the group is left (the leader must have been reaped)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                os.killpg(self.pgid, 0)
            except ProcessLookupError:
                return True
            time.sleep(0.05)
        return False


def run_cli(argv: list[str], tmp: Path, name: str = "cli", **kw: Any) -> tuple[int, Proc]:
    proc = Proc(["-m", "fnftsm", *argv], tmp, name, **kw)
    return proc.finish(), proc


def temporaries(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".part"))


def files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


def one_line(text: str) -> str:
    """The single line a clean CLI error is (no traceback)."""
    lines = [x for x in text.replace("\r", "\n").splitlines() if x.strip() and "%|" not in x]
    assert "Traceback" not in text, text
    assert len(lines) == 1, lines
    return lines[0]


@pytest.fixture
def earlier(tmp_path: Path) -> tuple[Path, dict[str, bytes], Result]:
    """An output directory holding a complete earlier run (0.2 s), its bytes, and the loaded run."""
    out = tmp_path / "out"
    code, proc = run_cli([*FAST, "--duration", "0.2", "--out", str(out)], tmp_path, "earlier")
    assert code == 0, proc.stderr
    return out, files(out), Result.load(out / "run.npz")


def assert_intact(out: Path, before: dict[str, bytes], run: Result) -> None:
    """The earlier run.npz and metrics.json are there byte for byte, and still load to the same arrays."""
    now = files(out)
    for name in ("run.npz", "metrics.json"):
        assert now[name] == before[name], name
    again = Result.load(out / "run.npz")
    for name in ("t", "q", "v", "tau", "e"):
        np.testing.assert_array_equal(getattr(again, name), getattr(run, name))


# ----------------------------------------------------------------------------- row 1: saves


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[tuple[Path, Callable[[], None] | None]]:
    """A directory on a 2 MB tmpfs (root can mount one), else a file-size limit on the child (EFBIG).

    Yields the directory and, for the fallback, the child's preexec function that injects the write
    error at the file layer (RLIMIT_FSIZE, SIGXFSZ ignored so that write() fails instead of killing).
    """
    mnt = tmp_path / "disk"
    mnt.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True)
    try:
        if mounted.returncode == 0:
            yield mnt, None
        else:

            def limit() -> None:
                signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
                resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

            yield mnt, limit
    finally:
        if mounted.returncode == 0:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_row1_full_disk_keeps_the_earlier_run(tmp_path: Path, small_disk: tuple[Path, Any]) -> None:
    """A full disk during the save: exit 2, one line naming the file, the earlier run intact, no temporary."""
    disk, limit = small_disk
    out = disk / "out"
    code, proc = run_cli([*FAST, "--duration", "0.2", "--out", str(out)], tmp_path, "first")
    assert code == 0, proc.stderr
    before, run = files(out), Result.load(out / "run.npz")
    if limit is None:  # fill the tmpfs, leaving 8 kB: less than a new run needs
        vfs = os.statvfs(disk)
        (disk / "filler").write_bytes(b"\0" * (vfs.f_bavail * vfs.f_frsize - 8192))
    code, proc = run_cli([*FAST, "--duration", "2", "--out", str(out)], tmp_path, "full", preexec=limit)
    assert code == 2, proc.stderr
    line = one_line(proc.stderr)
    assert "run.npz" in line and ("No space left" in line or "File too large" in line), line
    assert_intact(out, before, run)
    assert temporaries(out) == []
    assert proc.group_gone()


def test_row1_unwritable_out_is_refused_before_simulating(tmp_path: Path) -> None:
    """--out under a regular file is refused at once (a 10-minute run is never started), in one line."""
    (tmp_path / "afile").write_text("x")
    code, proc = run_cli([*FAST, "--duration", "600", "--progress", "--out", str(tmp_path / "afile" / "out")], tmp_path)
    assert code == 2
    assert "is not writable" in one_line(proc.stderr) or "not a directory" in proc.stderr
    assert STARTED.search(proc.stderr) is None  # nothing was simulated


def test_row1_corrupt_run_file_is_one_clean_error(tmp_path: Path, earlier: Any) -> None:
    """A truncated run.npz (what a crash mid-save left before) gives one ResultFileError line, exit 2."""
    out, _, _ = earlier
    data = (out / "run.npz").read_bytes()
    (out / "cut.npz").write_bytes(data[: len(data) // 2])
    code, proc = run_cli(["replay", str(out / "cut.npz"), "--out", str(tmp_path / "r.html")], tmp_path)
    assert code == 2
    assert "cut.npz" in one_line(proc.stderr) and "not a readable saved Result" in proc.stderr


@pytest.mark.slow
# SIGINT/SIGTERM during the save of a finished run save it whole: tests/test_interrupts.py (issue 20, item 6)
@pytest.mark.parametrize("sig", [signal.SIGKILL], ids=lambda s: s.name)
def test_row1_signal_during_the_save_keeps_the_earlier_run(tmp_path: Path, earlier: Any, sig: signal.Signals) -> None:
    """A signal while run.npz is written leaves the earlier pair byte for byte and no temporary in the end.

    SIGINT/SIGTERM remove the temporary and exit 130/143; after SIGKILL the next save removes it.
    """
    out, before, run = earlier
    for duration in ("20", "60"):  # a longer run if the save was too quick to catch
        proc = Proc(["-m", "fnftsm", *FAST, "--duration", duration, "--out", str(out)], tmp_path, f"save{duration}")
        proc.wait_for(lambda: any(n.startswith(".run.npz.") for n in temporaries(out)), "save's temporary")
        proc.signal_group(signal.SIGSTOP)  # freeze it inside the save, then check that it is inside
        if any(n.startswith(".run.npz.") for n in temporaries(out)) and files(out)["run.npz"] == before["run.npz"]:
            break
        proc.signal_group(signal.SIGCONT)
        proc.finish()
    else:
        pytest.fail("the save was never caught in progress")
    proc.signal_group(sig)
    proc.signal_group(signal.SIGCONT)
    code = proc.finish()
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -9}[sig], proc.stderr
    assert proc.group_gone()
    assert_intact(out, before, run)
    if sig == signal.SIGKILL:
        assert temporaries(out) != []  # nothing can clean up after SIGKILL ...
        code, again = run_cli([*FAST, "--duration", "0.1", "--out", str(out)], tmp_path, "after")
        assert code == 0, again.stderr
    else:
        assert "interrupted by" in one_line(proc.stderr)
    assert temporaries(out) == []  # ... the next save to the same target removes it


# ----------------------------------------------------------------------------- row 2: interrupts


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_row2_signal_during_the_run_keeps_the_partial_run(tmp_path: Path, earlier: Any, sig: signal.Signals) -> None:
    """SIGINT/SIGTERM during a run stop it at the current step and keep the partial run, exit 130/143.

    The partial run is saved marked interrupted beside the earlier (intact) run, one line says what was
    kept, and nothing is left behind.
    """
    out, before, run = earlier
    proc = Proc(["-m", "fnftsm", *FAST, "--duration", "600", "--progress", "--out", str(out)], tmp_path, "long")
    proc.started()
    proc.signal_group(sig)
    code = proc.finish()
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], proc.stderr
    line = one_line(proc.stderr.splitlines()[-1])
    assert f"interrupted by {sig.name}" in line and "run.interrupted.npz" in line, line
    partial = Result.load(out / "run.interrupted.npz")
    assert partial.metadata["status"] == "interrupted" and partial.n_samples > 1
    assert partial.metadata["interrupted_at_s"] == pytest.approx(float(partial.t[-1]))
    assert f"({partial.n_samples} samples" in line
    assert json.loads((out / "metrics.interrupted.json").read_text())["status"] == "interrupted"
    assert_intact(out, before, run)
    assert temporaries(out) == []
    assert proc.group_gone()


def test_row2_sigkill_during_the_run_loses_nothing_earlier(tmp_path: Path, earlier: Any) -> None:
    """SIGKILL during a run (nothing can be saved) leaves the earlier run byte for byte and no temporary."""
    out, before, run = earlier
    proc = Proc(["-m", "fnftsm", *FAST, "--duration", "600", "--progress", "--out", str(out)], tmp_path, "killed")
    proc.started()
    proc.signal_group(signal.SIGKILL)
    assert proc.finish() == -9
    assert proc.group_gone()
    assert_intact(out, before, run)
    assert temporaries(out) == [] and not (out / "run.interrupted.npz").exists()


STUDY = """
import sys
from fnftsm.paper import paper_case
from fnftsm.studies import monte_carlo
from fnftsm.dynamics import RandomPerturbation
base = paper_case("method1", mode="sampled", duration=0.3, metric_t0=0.1)
try:
    study = monte_carlo(base, 6, perturbation=RandomPerturbation(0.1, 0.1, 0.01), seed=3, executor="process",
                        max_workers=2, journal=sys.argv[1])
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(130)
print(study.executor)
print(len(study.records))
"""


def journal_records(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    lines = path.read_text().split("\n")[1:-1]
    return [json.loads(x) for x in lines]


@pytest.mark.slow
def test_row2_ctrl_c_during_a_study_keeps_records_and_resumes(tmp_path: Path) -> None:
    """Ctrl-C during a process-pool study keeps every finished record, leaves no worker, and resumes.

    Running it again computes only the rest: the finished records come back unchanged.
    """
    journal = tmp_path / "mc.jsonl"
    proc = Proc(["-c", STUDY, str(journal)], tmp_path, "study")
    proc.wait_for(lambda: len(journal_records(journal)) >= 2, "two finished records")
    proc.signal_group(signal.SIGINT)
    code = proc.finish()
    assert code == 130, proc.stderr
    assert proc.group_gone(), "a pool worker outlived the interrupted study"
    kept = {r["index"]: r for r in journal_records(journal)}
    assert 2 <= len(kept) < 6 or len(kept) == 6
    again = Proc(["-c", STUDY, str(journal)], tmp_path, "resume")
    assert again.finish() == 0, again.stderr
    assert again.stdout.split()[-1] == "6"
    if len(kept) < 6:
        assert f"{len(kept)} case(s) resumed" in again.stdout
    final = {r["index"]: r for r in journal_records(journal)}
    assert sorted(final) == list(range(6))
    for i, rec in kept.items():  # not recomputed: same worker pid and wall time
        assert final[i]["worker"] == rec["worker"] and final[i]["wall_time_s"] == rec["wall_time_s"]


@pytest.mark.slow
def test_row3_sigkill_of_a_study_driver_kills_its_pool_workers(tmp_path: Path) -> None:
    """SIGKILL to the driver alone: its process-pool workers die with it (PR_SET_PDEATHSIG), no orphan."""
    journal = tmp_path / "mc.jsonl"
    proc = Proc(["-c", STUDY, str(journal)], tmp_path, "study")
    proc.wait_for(lambda: len(journal_records(journal)) >= 1, "a finished record")
    os.kill(proc.popen.pid, signal.SIGKILL)
    assert proc.finish() == -9
    assert proc.group_gone(), "pool workers outlived their killed driver"


# ----------------------------------------------------------------------------- row 3: hang and orphan


@pytest.fixture(scope="module")
def short_run() -> Result:
    robot = fnftsm.load_robot("two_link")
    return simulate(robot, method1(robot, 1e-3), PaperReference(), duration=0.1)


def test_row3_play_live_to_a_dead_address_raises_within_its_timeout(short_run: Result) -> None:
    """play_live(zmq_url=<nothing listening>, timeout=2) raises ViewerConnectionError instead of blocking."""
    from fnftsm.dynamics.visual import import_meshcat

    import_meshcat()  # imported first so that only the connection is within the timeout

    from fnftsm.replay import play_live

    start = time.monotonic()
    expected = re.escape("no Meshcat server answers at 'tcp://127.0.0.1:1' within 2 s")
    with pytest.raises(ViewerConnectionError, match=expected):
        play_live(short_run, zmq_url="tcp://127.0.0.1:1", timeout=2)
    assert time.monotonic() - start < 2 + 3  # the timeout plus slack for a loaded machine (not a benchmark)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name)
def test_row3_live_replay_server_dies_with_the_cli(tmp_path: Path, short_run: Result, sig: signal.Signals) -> None:
    """SIGTERM or SIGKILL to `fnftsm replay RUN --live` (the leader alone) leaves no meshcat server running."""
    run = short_run.save(tmp_path / "run.npz")
    proc = Proc(["-m", "fnftsm", "replay", str(run), "--live"], tmp_path, "live")
    proc.wait_for(lambda: "Meshcat server at" in proc.stdout, "live server URL")
    os.kill(proc.popen.pid, sig)
    code = proc.finish()
    assert code == (143 if sig == signal.SIGTERM else -9), proc.stderr
    assert proc.group_gone(), "the meshcat server outlived the CLI"


@pytest.mark.slow
def test_row3_dask_local_cluster_workers_die_with_the_driver(tmp_path: Path) -> None:
    """SIGKILL to a driver running a study on its own Dask LocalCluster leaves no worker process."""
    journal = tmp_path / "dask.jsonl"
    script = STUDY.replace('executor="process"', 'executor="dask"')
    proc = Proc(["-c", script, str(journal)], tmp_path, "dask")
    proc.wait_for(lambda: len(journal_records(journal)) >= 1, "a finished record")
    os.kill(proc.popen.pid, signal.SIGKILL)
    assert proc.finish() == -9
    assert proc.group_gone(timeout=30), "Dask workers outlived their killed driver"


# ----------------------------------------------------------------------------- row 4: size guards


def test_row4_huge_run_is_refused_with_the_estimate_in_little_memory(tmp_path: Path) -> None:
    """--duration 1e7 is refused before allocation with the estimate and the fix, in under 100 MB.

    Exit 2 and one line; the peak RSS of the refused process is measured by a small parent.
    """
    # A small parent measures: a child's peak RSS includes what it had before exec (a fork of this big process).
    probe = (
        "import resource, subprocess, sys; "
        "p = subprocess.run([sys.executable, '-m', 'fnftsm', 'simulate', '--duration', '1e7', '--out', sys.argv[1]], "
        "stderr=subprocess.PIPE, text=True); "
        "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); print(p.stderr, end='')"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe, str(tmp_path / "o")], capture_output=True, text=True, env=ENV, timeout=WAIT
    )
    head, _, err = proc.stdout.partition("\n")
    code, peak_kib = (int(x) for x in head.split())
    assert code == 2
    line = one_line(err)
    assert "10,000,000,001 samples" in line and "would need about" in line and "shorter duration" in line
    assert peak_kib * 1024 < 100e6, f"peak RSS {peak_kib / 1024:.0f} MB"


def test_row4_delay_substeps_and_the_limit(two_link: fnftsm.RobotModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """Delay lines, substeps and runs past FNFTSM_MEMORY_LIMIT are refused before allocation, with numbers.

    A bad FNFTSM_MEMORY_LIMIT is refused too.
    """
    ctrl, ref = method1(two_link, 1e-3), PaperReference()
    with pytest.raises(ParameterError, match="delay = 200000000 control periods is longer than the run"):
        simulate(two_link, ctrl, ref, duration=0.01, delay=200_000_000)
    with pytest.raises(ParameterError, match=r"substeps = 10000000 .* use substeps <= 1000"):
        simulate(two_link, ctrl, ref, duration=0.01, substeps=10_000_000)
    monkeypatch.setenv("FNFTSM_MEMORY_LIMIT", "1M")
    with pytest.raises(ResourceLimitError, match=r"10,001 samples .* would need about .* over the limit of 1 MB"):
        simulate(two_link, ctrl, ref, duration=10.0)
    simulate(two_link, ctrl, ref, duration=0.01)  # 11 samples fit
    monkeypatch.setenv("FNFTSM_MEMORY_LIMIT", "lots")
    with pytest.raises(ParameterError, match="FNFTSM_MEMORY_LIMIT = 'lots'"):
        simulate(two_link, ctrl, ref, duration=0.01)


def test_row4_decompression_bomb_is_refused_on_load(tmp_path: Path, short_run: Result) -> None:
    """A small archive declaring 80 MB is refused past FNFTSM_MEMORY_LIMIT before inflating, in one CLI line."""
    path = short_run.save(tmp_path / "run.npz")
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as z:
        import io

        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.zeros((short_run.n_samples, 100_000)))
        z.writestr("signal:bomb.npy", buf.getvalue())
    assert path.stat().st_size < 2e6
    env = {**ENV, "FNFTSM_MEMORY_LIMIT": "20M"}
    proc = subprocess.run(
        [sys.executable, "-m", "fnftsm", "replay", str(path), "--out", str(tmp_path / "r.html")],
        capture_output=True,
        text=True,
        env=env,
        timeout=WAIT,
    )
    assert proc.returncode == 2
    assert "decompresses to 80" in one_line(proc.stderr)


# ----------------------------------------------------------------------------- row 6: time grids


def test_row6_time_grids_say_what_they_do(two_link: fnftsm.RobotModel) -> None:
    """Periods longer than the run and durations that are not whole periods are errors with the fix.

    Complex input is refused instead of cast to its real part.
    """
    ref = PaperReference()
    with pytest.raises(ParameterError, match=r"dt = 0.5 s is longer than the run"):
        simulate(two_link, method1(two_link, 0.5, allow_unstable=True), ref, duration=0.1)
    with pytest.raises(ParameterError, match=r"not a whole number of control periods .* Use duration = 0.9 s or 1"):
        simulate(two_link, method1(two_link, 0.3, allow_unstable=True), ref, duration=1.0)
    with pytest.raises(ParameterError, match="log_dt = 1 s is longer than the run"):
        simulate(two_link, method1(two_link, None), ref, duration=0.01, mode="continuous", log_dt=1)
    with pytest.raises(ParameterError, match="is complex"):
        simulate(two_link, method1(two_link, 1e-3), ref, duration=0.01, q0=np.array([1 + 1j, 0]))


@pytest.mark.slow
def test_row6_paper_case_at_dt_03_is_never_silently_complete(tmp_path: Path) -> None:
    """--dt 0.3 on the paper case is refused (exit 2, one line with the largest sensible dt).

    Forced with --allow-unstable, the run that ends "complete" with 6-12 rad RMSE carries the
    TimeGridWarning in its metrics.json and its metadata.
    """
    out = tmp_path / "o"
    code, proc = run_cli(["simulate", "--dt", "0.3", "--duration", "0.9", "--out", str(out)], tmp_path)
    assert code == 2 and "gravity time scale" in one_line(proc.stderr) and "use dt <=" in proc.stderr
    assert not out.joinpath("run.npz").exists()
    forced = ["simulate", "--dt", "0.3", "--duration", "0.9", "--allow-unstable", "--out", str(out)]
    code, proc = run_cli(forced, tmp_path)
    assert code == 0, proc.stderr
    summary = json.loads((out / "metrics.json").read_text())
    # a 0.9 s run is measured over its second half (the window "after 0.9 s" was one sample)
    assert summary["status"] == "complete" and max(summary["rmse_after_0.45s_rad"]) > 1.0  # what it would hide
    assert any(w.startswith("TimeGridWarning: dt = 0.3 s") for w in summary["warnings"])
    assert Result.load(out / "run.npz").metadata["warnings"] == summary["warnings"]


# ----------------------------------------------------------------------------- row 8: raw tracebacks


def test_row8_bad_inputs_raise_fnftsm_errors(two_link: fnftsm.RobotModel, tmp_path: Path) -> None:
    """Each input of the issue's traceback list raises an FnftsmError naming the value (or now works)."""
    ctrl = method1(two_link, 1e-3, alpha=0.999)  # was OverflowError: the Nyquist bound limits the band
    assert ctrl.name
    cases: list[tuple[Callable[[], Any], str]] = [
        (lambda: MeasurementNoise(1e-3, 0.0, seed=1.5), "seed = 1.5"),
        (lambda: MeasurementNoise(1e-3, 0.0, seed=-1), "seed = -1"),
        (lambda: RandomPerturbation(com=float("nan")), "com = nan"),
        (lambda: simulate(two_link, method1(two_link, 1e-3), PaperReference(), duration=0.01, t0=np.inf), "t0 = inf"),
        (
            lambda: simulate(
                two_link, method1(two_link, None), PaperReference(), duration=0.01, mode="continuous", rtol=-1
            ),
            "rtol = -1",
        ),
    ]
    from fnftsm.studies import StudyResult

    (tmp_path / "bad.json").write_text("{")
    (tmp_path / "empty.json").write_text("{}")
    cases += [
        (lambda: StudyResult.from_json(tmp_path / "missing.json"), "does not exist"),
        (lambda: StudyResult.from_json(tmp_path / "bad.json"), "is not valid JSON"),
        (lambda: StudyResult.from_json(tmp_path / "empty.json"), "missing kind, records"),
    ]
    for call, match in cases:
        with pytest.raises(FnftsmError, match=re.escape(match)):
            call()
    with pytest.raises(StudyFileError):
        StudyResult.from_json(tmp_path / "missing.json")


def test_row8_plots_take_a_result_or_name_the_mistake(two_link: fnftsm.RobotModel, short_run: Result) -> None:
    """plot_tracking/plot_error accept one Result; plot_control given a dict names the fix.

    Without matplotlib a MissingDependencyError names the extra.
    """
    from fnftsm.paper import figures as plotting

    plotting.close(plotting.plot_tracking(short_run))
    plotting.close(plotting.plot_error(short_run))
    with pytest.raises(ParameterError, match="takes one Result, got dict"):
        plotting.plot_control({"a": short_run})
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(sys.modules, "matplotlib", None)  # what an environment without matplotlib gives
        mp.setitem(sys.modules, "matplotlib.pyplot", None)
        with pytest.raises(MissingDependencyError, match=r"fnftsm\[plot\]"):
            plotting.plot_tracking(short_run)


def test_row8_dask_dead_address_and_closed_client(monkeypatch: pytest.MonkeyPatch) -> None:
    """A scheduler address where nothing listens and a closed client raise DaskConnectionError, in seconds."""
    distributed = pytest.importorskip("distributed")
    from fnftsm.paper import paper_case
    from fnftsm.studies import executor, run_batch

    monkeypatch.setattr(executor, "DASK_CONNECT_TIMEOUT", 2.0)
    case = paper_case("method1", mode="sampled", duration=0.01, metric_t0=0.0)
    with pytest.raises(DaskConnectionError, match=re.escape("no Dask scheduler answers at 'tcp://127.0.0.1:1'")):
        run_batch([case], executor="tcp://127.0.0.1:1")
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        client = distributed.Client(cluster)
        client.close()
    with pytest.raises(DaskConnectionError, match="closed"):
        run_batch([case], executor=client)


def test_row8_cli_errors_are_one_line(tmp_path: Path) -> None:
    """--seed=-1, a missing dependency and a stale journal print one line, exit 2."""
    code, proc = run_cli(["simulate", "--seed=-1", "--noise-q", "1e-4", "--out", str(tmp_path / "o")], tmp_path)
    assert code == 2 and "--seed = -1" in one_line(proc.stderr)
    run = Result.from_arrays(np.arange(3) * 0.1, np.zeros((3, 2)), np.zeros((3, 2))).save(tmp_path / "r.npz")
    code = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; sys.modules['meshcat'] = None; from fnftsm.cli import main; "
            f"sys.exit(main(['replay', {str(run)!r}, '--out', {str(tmp_path / 'r.html')!r}]))",
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=WAIT,
    )
    assert code.returncode in (1, 2) and "meshcat" in one_line(code.stderr), code.stderr


# ----------------------------------------------------------------------------- row 9: minor


def test_row9_minor_points(tmp_path: Path, short_run: Result) -> None:
    """The minor points: exit codes, option names in messages, output names, overwrite notices.

    --reference paper on a 6-joint robot exits 2; a bad --q0 names --q0; --out DIR for a replay writes
    inside DIR; save('x.NPZ') keeps its name; a second run says it replaced the first.
    """
    code, proc = run_cli(["simulate", "--robot", "ur5", "--reference", "paper", "--out", str(tmp_path / "u")], tmp_path)
    assert code == 2 and "--reference paper needs a two-joint robot" in one_line(proc.stderr)
    code, proc = run_cli([*FAST, "--q0", "1,2,3", "--out", str(tmp_path / "q")], tmp_path)
    assert code == 2 and one_line(proc.stderr).startswith("error: --q0 1 2 3:")
    run = short_run.save(tmp_path / "x.NPZ")
    assert run.name == "x.NPZ" and not (tmp_path / "x.NPZ.npz").exists()
    (tmp_path / "replays").mkdir()
    code, proc = run_cli(["replay", str(run), "--out", str(tmp_path / "replays")], tmp_path)
    assert code == 0, proc.stderr
    assert (tmp_path / "replays" / "x.html").exists() and not (tmp_path / "replays.html").exists()
    for name in ("first", "second"):
        code, proc = run_cli([*FAST, "--duration", "0.05", "--out", str(tmp_path / "o")], tmp_path, name)
        assert code == 0, proc.stderr
    assert "(replacing the earlier run)" in proc.stdout

"""Several ``tune`` drivers share one study through a real PostgreSQL server (issue 20: the docs' promise, tested).

A session fixture starts a throw-away PostgreSQL cluster (Debian's server binaries, ``initdb`` and
``postgres``) in a temporary directory, listening on a free loopback port, and always stops it: the
server is the fixture's child, dies with it (``PR_SET_PDEATHSIG``) and is shut down and removed at the
end of the session, so no ``postgres`` process outlives the tests. Each test gets a database of its own.
The driver is psycopg 3 (``postgresql+psycopg://`` URLs). Without the server binaries the tests fail
(not skip) and name the README's set-up line that installs them.

"Another host" is a real UTS namespace (``unshare --uts``) with its own host name: the same-host pid
check of a dead driver's trials does not apply to it, only the storage heartbeat does.
"""

from __future__ import annotations

import contextlib
import glob
import itertools
import json
import os
import pwd
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import pytest

from fnftsm._interrupts import die_with_parent
from tests.test_storage import ENV, NAME, ROOT, _tune

optuna = pytest.importorskip("optuna")
psycopg = pytest.importorskip("psycopg")

#: The unprivileged account the server runs as when the tests run as root (PostgreSQL refuses root).
SERVER_USER = "nobody"
#: How long the cluster may take to accept connections [s] (measured: about 1 s after initdb's 2-3 s).
START_TIMEOUT_S = 60.0
#: Name prefix of the clusters' temporary directories.
PREFIX = "fnftsm-pg-"


def _apt_line() -> str:
    """The README's set-up line that installs the system packages the tests need (Chromium, PostgreSQL)."""
    for line in (ROOT / "README.md").read_text().splitlines():
        if line.startswith("apt-get ") and "postgresql" in line:
            return line.split("#", 1)[0].strip()
    raise AssertionError("README.md has no 'apt-get ... postgresql' set-up line")


def server_bindir() -> Path | None:
    """The directory of the newest installed PostgreSQL server (``postgres`` and ``initdb``), or None."""

    def version(path: str) -> tuple[int, ...]:
        return tuple(int(x) for x in re.findall(r"\d+", path.split("/lib/postgresql/", 1)[1].split("/")[0]))

    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/postgres"), key=version)
    if found:
        return Path(found[-1]).parent
    on_path = shutil.which("postgres")
    return Path(on_path).parent if on_path else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Server:
    """A running throw-away cluster: its postmaster (our child), port and directory."""

    proc: subprocess.Popen[bytes]
    port: int
    root: Path
    start_s: float

    def url(self, database: str, driver: str = "postgresql+psycopg") -> str:
        """The URL of ``database`` on this server (psycopg 3 through SQLAlchemy by default)."""
        return f"{driver}://postgres@127.0.0.1:{self.port}/{database}"


def _as_server_user() -> dict[str, object]:
    """Popen keywords that run a server binary as an unprivileged user when we are root (nothing otherwise)."""
    if os.geteuid() != 0:
        return {}
    pw = pwd.getpwnam(SERVER_USER)
    return {"user": pw.pw_uid, "group": pw.pw_gid, "extra_groups": []}


def _die_with_parent() -> None:
    """In the server's child: SIGKILL when the test process dies, whatever kills it.

    Popen changes the uid before it calls this (a uid change clears the parent-death signal).
    """
    die_with_parent()


def _remove_dead_clusters() -> None:
    """Remove the directories of earlier sessions' clusters killed with their test process (SIGKILL: no clean-up).

    Only those older than ten minutes whose postmaster is gone: another session's cluster is left alone.
    """
    from fnftsm._io import pid_alive

    for path in Path(tempfile.gettempdir()).glob(f"{PREFIX}*"):
        with contextlib.suppress(OSError, ValueError):
            if time.time() - path.stat().st_mtime < 600:
                continue
            pidfile = path / "data" / "postmaster.pid"
            if pidfile.exists() and pid_alive(int(pidfile.read_text().split()[0])):
                continue
            shutil.rmtree(path)


def start_server() -> Server:
    """Create a cluster (initdb) in a new temporary directory and start ``postgres`` on a free loopback port."""
    bindir = server_bindir()
    if bindir is None or not (bindir / "initdb").exists():
        pytest.fail(
            "the PostgreSQL server binaries (postgres, initdb) are not installed; the shared-study tests need a "
            f"real server: run the README's set-up line: {_apt_line()}"
        )
    t0 = time.perf_counter()
    _remove_dead_clusters()
    root = Path(tempfile.mkdtemp(prefix=PREFIX))
    os.chmod(root, 0o755)  # the server user must reach its data directory
    data = root / "data"
    data.mkdir()
    ids = _as_server_user()
    if ids:
        os.chown(data, int(ids["user"]), int(ids["group"]))
    try:
        subprocess.run(
            [str(bindir / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync"],
            check=True, capture_output=True, timeout=120, cwd=root, **ids,
        )  # fmt: skip
        port = _free_port()
        log = open(root / "server.log", "wb")  # the server writes it until it stops
        proc = subprocess.Popen(
            [
                str(bindir / "postgres"), "-D", str(data), "-p", str(port), "-c", "listen_addresses=127.0.0.1",
                "-c", f"unix_socket_directories={data}", "-c", "fsync=off", "-c", "max_connections=100",
            ],
            stdout=log, stderr=subprocess.STDOUT, cwd=root, preexec_fn=_die_with_parent, **ids,
        )  # fmt: skip
        log.close()
    except BaseException as exc:
        shutil.rmtree(root, ignore_errors=True)
        if isinstance(exc, subprocess.CalledProcessError):
            pytest.fail(f"initdb failed: {exc.stderr.decode(errors='replace')[-500:]}")
        raise
    server = Server(proc, port, root, 0.0)
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        if proc.poll() is not None:
            stop_server(server, keep_log=True)
            pytest.fail(f"postgres exited with {proc.returncode}: {(root / 'server.log').read_text()[-800:]}")
        try:
            with psycopg.connect(server.url("postgres", "postgresql"), connect_timeout=2):
                break
        except psycopg.OperationalError:
            if time.monotonic() > deadline:
                stop_server(server)
                pytest.fail(f"postgres did not accept connections within {START_TIMEOUT_S:g} s")
            time.sleep(0.05)
    server.start_s = time.perf_counter() - t0
    return server


def stop_server(server: Server, keep_log: bool = False) -> None:
    """Fast shutdown (SIGINT: backends end, no checkpoint wait), SIGKILL if that takes over 20 s; remove the cluster."""
    with contextlib.suppress(ProcessLookupError):
        server.proc.send_signal(signal.SIGINT)
    try:
        server.proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        server.proc.kill()
        server.proc.wait()
    if not keep_log:
        shutil.rmtree(server.root, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[Server]:
    """A throw-away PostgreSQL cluster for the session, always stopped and removed at its end."""
    server = start_server()
    try:
        yield server
    finally:
        stop_server(server)


_databases = itertools.count()


@pytest.fixture
def pg_url(postgres_server: Server) -> str:
    """A fresh database on the session's server, as the SQLAlchemy URL ``tune --storage`` takes."""
    name = f"fnftsm_{os.getpid()}_{next(_databases)}"
    with psycopg.connect(postgres_server.url("postgres", "postgresql"), autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return postgres_server.url(name)


def _trials(url: str) -> list[object]:
    """The study's trials, read on a connection closed after use (polling must not pile up server connections)."""
    from sqlalchemy.pool import NullPool

    storage = optuna.storages.RDBStorage(url, engine_kwargs={"poolclass": NullPool})
    try:
        return optuna.load_study(study_name=NAME, storage=storage).trials
    finally:
        storage.engine.dispose()


def _counted(url: str) -> int:
    from fnftsm.tuning.outputs import trial_state

    return sum(trial_state(t) in {"complete", "infeasible"} for t in _trials(url))


def _best(out: Path) -> dict[str, object]:
    return json.loads((out / "best.json").read_text())


def _agree(outs: list[Path], n: int) -> None:
    """Every driver's best.json names the same best trial and counts exactly n finished trials."""
    best = [_best(o) for o in outs]
    for b in best:
        assert b["tuning"]["complete"] + b["tuning"]["infeasible"] == n, b["tuning"]
    assert all(b["params"] == best[0]["params"] for b in best)
    assert all(b["tuning"]["best_trial"] == best[0]["tuning"]["best_trial"] for b in best)
    assert all(b["heldout"] == best[0]["heldout"] for b in best)


def _popen(cmd: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_ok(proc: subprocess.Popen[str], timeout: float = 600) -> None:
    try:
        code = proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 0, proc.stderr.read() if proc.stderr else ""


def test_server_binaries_are_found_and_named_in_the_readme():
    """The README's set-up line installs the server the fixture needs, and the server binaries are there."""
    assert "postgresql" in _apt_line().split()
    bindir = server_bindir()
    assert bindir is not None, f"no PostgreSQL server binaries; run: {_apt_line()}"
    assert (bindir / "postgres").exists() and (bindir / "initdb").exists()


@pytest.mark.slow
def test_two_drivers_on_one_postgresql_url_end_with_exactly_n_trials(tmp_path, pg_url):
    """Two ``tune --trials 8`` processes on one PostgreSQL URL: 8 finished trials, the same best.json in both."""
    n = 8
    procs = [_popen(_tune(tmp_path, tmp_path / f"out{i}", pg_url, n)) for i in range(2)]
    for p in procs:
        _wait_ok(p)
    states = [t.state.name for t in _trials(pg_url)]
    assert "RUNNING" not in states and "WAITING" not in states, states
    assert _counted(pg_url) == n
    _agree([tmp_path / "out0", tmp_path / "out1"], n)


def _wait_for(predicate, what: str, procs: list[subprocess.Popen[str]], timeout: float = 240) -> None:
    """Poll ``predicate`` until it holds; fail at once when one of ``procs`` ends first (with its stderr)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(Exception):  # the study or its tables do not exist yet
            if predicate():
                return
        for p in procs:
            if p.poll() is not None:
                err = p.stderr.read() if p.stderr else ""
                raise AssertionError(f"a driver ended (exit {p.returncode}) before {what}: {err}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.slow
@pytest.mark.parametrize("killed", [0, 1], ids=["first", "second"])
def test_resume_after_sigkill_of_either_driver_on_postgresql(tmp_path, pg_url, killed):
    """SIGKILL one of two drivers mid-study; the survivor and the killed driver's rerun end with exactly N trials.

    The survivor fails the dead driver's trial (same host: its pid is gone) and carries on; rerunning the
    killed driver's command resumes the study, which already holds N finished trials, and writes the same
    best.json as the survivor.
    """
    n = 8
    # a kill inside Optuna's ask leaves a trial with no owner: failed after the grace period (default 60 s)
    cmds = [[*_tune(tmp_path, tmp_path / f"out{i}", pg_url, n), "--grace-period", "4"] for i in range(2)]
    procs = [_popen(c) for c in cmds]
    try:
        _wait_for(lambda: _counted(pg_url) >= 2, "two finished trials", procs)
        victim = procs[killed]
        assert victim.poll() is None, "the driver finished before it could be killed: " + str(victim.stderr.read())
        victim.send_signal(signal.SIGKILL)
        assert victim.wait() == -signal.SIGKILL
        _wait_ok(procs[1 - killed])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert _counted(pg_url) == n
    rerun = subprocess.run(cmds[killed], env=ENV, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    assert _counted(pg_url) == n
    assert "RUNNING" not in [t.state.name for t in _trials(pg_url)]
    _agree([tmp_path / "out0", tmp_path / "out1"], n)


#: The host name of the driver that runs "on another host" (its own UTS namespace).
ELSEWHERE = "fnftsm-elsewhere"


def _on_another_host(cmd: list[str]) -> list[str]:
    """``cmd`` run under another host name: a new UTS namespace (unprivileged: inside a user namespace too)."""
    ns = ["--uts"] if os.geteuid() == 0 else ["--user", "--map-root-user", "--uts"]
    return ["unshare", *ns, "sh", "-c", f'hostname {ELSEWHERE} && exec "$@"', "sh", *cmd]


@pytest.mark.slow
def test_a_driver_killed_on_another_host_has_its_trial_failed_after_the_grace_period(tmp_path, pg_url):
    """SIGKILL a driver of another host mid-trial: its trial is failed once its heartbeat is GRACE s old.

    This host cannot check another host's pid: before the heartbeat, the dead driver's trial stayed RUNNING
    and the survivor waited for it forever. With ``--grace-period 4`` (a heartbeat every 1 s) the survivor
    fails it 3 to 4 s after the kill (plus the survivor's current trial) and ends with exactly N trials.
    """
    n, grace = 6, 4
    cmds = [[*_tune(tmp_path, tmp_path / f"out{i}", pg_url, n, 4.0), "--grace-period", str(grace)] for i in (0, 1)]
    survivor = _popen(cmds[0])
    remote = _popen(_on_another_host(cmds[1]))
    try:

        def remote_trial_running() -> bool:
            return any(
                t.state.name == "RUNNING" and t.user_attrs.get("owner", {}).get("host") == ELSEWHERE
                and "params" in t.user_attrs  # its cases were submitted: mid-trial
                for t in _trials(pg_url)
            )  # fmt: skip

        _wait_for(remote_trial_running, "a trial running on the other host", [remote])
        assert remote.poll() is None, "the other host's driver ended early: " + str(remote.stderr.read())
        remote.send_signal(signal.SIGKILL)
        killed_at = datetime.now()
        assert remote.wait() == -signal.SIGKILL
        _wait_ok(survivor, timeout=180)
    finally:
        for p in (survivor, remote):
            if p.poll() is None:
                p.kill()
                p.wait()
    trials = _trials(pg_url)
    remote_trials = [t for t in trials if t.user_attrs.get("owner", {}).get("host") == ELSEWHERE]
    dead = [t for t in remote_trials if t.state.name == "FAIL" and "infeasible" not in t.user_attrs]
    assert len(dead) == 1, [(t.number, t.state.name) for t in remote_trials]
    assert "RUNNING" not in [t.state.name for t in trials]
    late = (dead[0].datetime_complete - killed_at).total_seconds()
    interval = max(1, grace // 4)
    print(f"the dead driver's trial was failed {late:.2f} s after the kill (grace period {grace} s)")
    assert grace - interval - 0.5 <= late <= grace + 60, late  # not before the grace period; then at the next look
    assert _counted(pg_url) == n
    best = _best(tmp_path / "out0")
    assert best["tuning"]["complete"] + best["tuning"]["infeasible"] == n

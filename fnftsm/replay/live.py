"""Live playback of results in a running Meshcat server, viewed in a browser.

:func:`play_live` starts meshcat's ZMQ/web server as a subprocess (as ``meshcat.Visualizer()``
does), pushes the replay scene and its animation clip to it, and returns a :class:`LiveReplay`
that owns the server: closing it (or leaving its ``with`` block, normally or by an exception)
kills the server process, so no stray server outlives the replay. Open :attr:`LiveReplay.url`
in a browser to watch; the server sends the whole scene, animation included, to every browser
that connects, at any time.

Three meshcat pitfalls are avoided here: image capture (``get_image``) is never called (without
a connected browser it blocks forever); every socket round trip, the first included, has a
timeout, so an address where nothing listens raises :class:`~fnftsm.errors.ViewerConnectionError`
within ``timeout`` instead of hanging; and the server is started in this process's process group
and tied to this process (``PR_SET_PDEATHSIG``), so it dies with it whatever kills it, SIGKILL
included (meshcat's own launcher starts it in a new session, where it outlives its parent).
When connecting to an existing server (``zmq_url=``), the scene is cleared with
``vis["/"].delete()`` first: ``vis.delete()`` would leave the previous root-level animation in place.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import selectors
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from types import TracebackType
from typing import IO, Any

from fnftsm._interrupts import die_with_parent
from fnftsm.dynamics import RobotModel
from fnftsm.dynamics import visual as vz
from fnftsm.errors import FnftsmError, ViewerConnectionError
from fnftsm.replay.recorder import _check_positive
from fnftsm.replay.scene import ReplayScene, node_matrix
from fnftsm.result import Result

__all__ = ["LiveReplay", "play_live"]


class LiveReplay:
    """A replay pushed to a Meshcat server; a context manager that shuts the server down.

    Args:
        results: one result or several.
        fps: frame rate of the animation clip and of :meth:`stream` [1/s].
        zmq_url: an existing server's ZMQ address (e.g. ``"tcp://127.0.0.1:6000"``) to use
            instead of starting one; that server is left running on close.
        timeout: longest wait for a server reply [s].
        animate: load the animation clip (the browser plays and scrubs it); with False, drive the
            robots with :meth:`stream` only.
        autoplay: start the clip as soon as a browser shows it.
        robots: as for :func:`~fnftsm.replay.record_replay` (likewise ``labels``, ``colors``,
            ``show_reference``, ``reference_style``, ``spacing``, ``ee_frame``).

    Raises:
        ParameterError: bad arguments (as for :func:`~fnftsm.replay.record_replay`).
    """

    def __init__(
        self,
        results: Result | Sequence[Result],
        *,
        fps: float = 30,
        zmq_url: str | None = None,
        timeout: float = 10.0,
        animate: bool = True,
        autoplay: bool = True,
        robots: RobotModel | Sequence[RobotModel | None] | None = None,
        labels: Sequence[str] | None = None,
        colors: Sequence[Any] | None = None,
        show_reference: bool = True,
        reference_style: str = "ghost",
        spacing: float | None = None,
        ee_frame: str | None = None,
    ) -> None:
        _check_positive("fps", fps)
        _check_positive("timeout", timeout)
        self.scene = ReplayScene(
            results,
            robots=robots,
            labels=labels,
            colors=colors,
            show_reference=show_reference,
            reference_style=reference_style,
            spacing=spacing,
            ee_frame=ee_frame,
        )
        self.fps = float(fps)
        self.zmq_url = zmq_url
        self.timeout = float(timeout)
        self.animate = bool(animate)
        self.autoplay = bool(autoplay)
        self.vis: Any = None
        self.server: Any = None  # the subprocess.Popen of a server we started
        self.web_url: str | None = None
        self.n_frames = 0

    # ------------------------------------------------------------------ lifecycle
    @property
    def url(self) -> str:
        """The page to open in a browser (``http://127.0.0.1:PORT/static/``)."""
        if self.web_url is None:
            raise FnftsmError("the live replay is not started; call start() or use it in a with block")
        return self.web_url

    @property
    def server_pid(self) -> int | None:
        """Process id of the server this replay started, or None."""
        return None if self.server is None else int(self.server.pid)

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`close`."""
        return self.vis is not None

    def start(self) -> LiveReplay:
        """Start (or connect to) the server and push the scene; on any error the server is shut down."""
        if self.vis is not None:
            return self
        meshcat = vz.import_meshcat()

        try:
            url = self.zmq_url
            if url is None:
                self.server, url = _start_server(self.timeout)
            window = _connect(url, self.timeout)
            self.web_url = window.web_url
            self.vis = meshcat.Visualizer(window=window)
            if self.zmq_url is not None:
                # vis.delete() only clears /meshcat; the root-level animation would survive it.
                self.vis["/"].delete()
            self.scene.load(self.vis)
            if self.animate:
                self.n_frames = self.scene.animate(self.vis, self.fps, play=self.autoplay)
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Close the socket and kill the server this replay started (idempotent)."""
        vis, self.vis = self.vis, None
        if vis is not None:
            with contextlib.suppress(Exception):
                vis.window.zmq_socket.close(linger=0)
        server, self.server = self.server, None
        if server is not None:
            with contextlib.suppress(ProcessLookupError, OSError):
                server.kill()
            with contextlib.suppress(Exception):
                server.wait(timeout=10)
            for pipe in (server.stdout, server.stderr):
                if pipe is not None:
                    with contextlib.suppress(OSError):
                        pipe.close()

    def __enter__(self) -> LiveReplay:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:
        # Last resort only: the with block or close() is the way to stop the server.
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------------------ driving
    def stream(self, *, speed: float = 1.0, realtime: bool = True) -> int:
        """Drive the robots frame by frame with ``set_transform`` (no animation clip needed).

        Use with ``animate=False``, or while the clip is paused, so that the two do not fight.

        Args:
            speed: playback speed (2 plays twice as fast).
            realtime: pace frames at ``speed / fps``; False sends them as fast as possible.

        Returns:
            The number of frames sent.

        Raises:
            FnftsmError: the replay is not started, or the server stopped answering.
        """
        if self.vis is None:
            raise FnftsmError("the live replay is not started; call start() or use it in a with block")
        _check_positive("speed", speed)
        times, nodes = self.scene.sample(self.fps)
        start = time.monotonic()
        try:
            for k in range(times.size):
                if realtime:
                    delay = start + k / (self.fps * speed) - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                for path, pos, quat, scale in nodes:
                    self.vis[path].set_transform(node_matrix(pos[k], quat[k], scale))
        except Exception as exc:
            import zmq

            if isinstance(exc, zmq.ZMQError):
                raise FnftsmError(f"the Meshcat server stopped answering ({exc}); restart the live replay") from exc
            raise
        return int(times.size)


def play_live(results: Result | Sequence[Result], **options: Any) -> LiveReplay:
    """Start a Meshcat server and play results in it; returns a started :class:`LiveReplay`.

    Use it as a context manager so that the server is shut down afterwards::

        with play_live([run_a, run_b]) as live:
            print("open", live.url)
            input("press Enter to stop")

    Args:
        results: one result or several.
        **options: the keyword arguments of :class:`LiveReplay`.

    Returns:
        The started live replay (its server is killed by ``close()`` or at the end of the
        ``with`` block, also on errors).
    """
    return LiveReplay(results, **options).start()


def _window_class() -> Any:
    from meshcat.visualizer import ViewerWindow

    class _TimedWindow(ViewerWindow):
        """A ViewerWindow whose socket has its timeouts before the first round trip (the web URL request)."""

        timeout_ms = 10_000

        def connect_zmq(self) -> None:
            import zmq

            old = getattr(self, "zmq_socket", None)  # meshcat connects twice and leaves the first socket open
            if old is not None:
                old.close(linger=0)
            super().connect_zmq()
            self.zmq_socket.setsockopt(zmq.RCVTIMEO, self.timeout_ms)
            self.zmq_socket.setsockopt(zmq.SNDTIMEO, self.timeout_ms)
            self.zmq_socket.setsockopt(zmq.LINGER, 0)

    return _TimedWindow


def _connect(url: str, timeout: float) -> Any:
    """A meshcat window on the server at ``url``; ViewerConnectionError when none answers within ``timeout``."""
    import zmq

    cls = _window_class()
    cls.timeout_ms = max(1, int(1000 * timeout))
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL
            return cls(zmq_url=url, start_server=False, server_args=[])
    except zmq.ZMQError as exc:
        raise ViewerConnectionError(
            f"no Meshcat server answers at {url!r} within {timeout:g} s ({exc}); check the address, start a "
            "server (meshcat-server) or leave zmq_url unset to start one"
        ) from exc


def _drain(pipe: IO[bytes]) -> None:
    """Read a pipe to its end so that the server never blocks on a full pipe."""
    with contextlib.suppress(OSError, ValueError):
        while pipe.read(65536):
            pass


def _start_server(timeout: float) -> tuple[subprocess.Popen[bytes], str]:
    """Start meshcat's ZMQ/web server as a child tied to this process; return it and its ZMQ URL.

    Raises:
        ViewerConnectionError: the server did not report its address within ``timeout``.
    """
    import meshcat
    from meshcat.servers.zmqserver import match_zmq_url

    env = dict(os.environ)
    site = os.path.dirname(os.path.dirname(os.path.abspath(meshcat.__file__)))
    env["PYTHONPATH"] = os.pathsep.join(x for x in (site, env.get("PYTHONPATH", "")) if x)
    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        preexec_fn=functools.partial(die_with_parent, os.getpid()),
    )
    if proc.stdout is None or proc.stderr is None:  # pragma: no cover - PIPE always gives both
        raise ViewerConnectionError("the Meshcat server's output pipes could not be opened")
    deadline = time.monotonic() + timeout
    buffer = b""
    url: str | None = None
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while url is None:
            left = deadline - time.monotonic()
            if left <= 0 or proc.poll() is not None:
                break
            if not sel.select(timeout=left):
                continue
            chunk = os.read(proc.stdout.fileno(), 4096)
            if not chunk:
                break
            buffer += chunk
            for line in buffer.decode("utf-8", "replace").splitlines():
                if "zmq_url" in line:
                    url = match_zmq_url(line.strip())
    if url is None:
        proc.kill()
        proc.wait()
        err = proc.stderr.read().decode("utf-8", "replace").strip()[-500:]
        raise ViewerConnectionError(
            f"the Meshcat server did not start within {timeout:g} s (exit status {proc.returncode}); "
            f"{err or 'no output'}"
        )
    for pipe in (proc.stdout, proc.stderr):
        threading.Thread(target=_drain, args=(pipe,), daemon=True).start()
    return proc, url

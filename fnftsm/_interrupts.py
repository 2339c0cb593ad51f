"""Process signals: SIGINT and SIGTERM as a stop request read by the running loop; children that die with the parent."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

from fnftsm.errors import Terminated

__all__ = ["STOP", "StopRequest", "die_with_parent", "interrupt"]


class StopRequest:
    """SIGINT and SIGTERM turned into a request that long loops read at points where stopping is safe.

    While installed (main thread only; elsewhere nothing changes), the first SIGINT or SIGTERM
    sets :attr:`signal` and nothing is raised at that moment: the sampled loop stops at the end of
    the current step, keeping every sample so far, and a study or tuning driver stops at its next
    :meth:`check`, between two storage operations. Raising the interrupt wherever the signal happens
    to land would cut a storage transaction or an Optuna ``ask`` in half: the trial it created would
    stay ``RUNNING`` and the transaction's SQLite lock would stall the clean-up (``tune`` left trials
    ``RUNNING`` after SIGTERM about one run in ten that way). Inside :meth:`waiting` (a blocking wait for
    workers, where nothing is half-done) the signal raises at once. A second signal of the same kind
    raises ``KeyboardInterrupt`` at once, wherever it lands. A signal that was ignored (``SIG_IGN``,
    e.g. under ``nohup``) stays ignored.

    Installs nest (a simulation inside a tuning trial shares the driver's request); the outermost
    :meth:`restore` puts the earlier handlers back. Use it as a context manager: a request still
    pending when the outermost block ends is raised there, so no signal is ever dropped.
    """

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict[int, Any] = {}
        self._depth = 0
        self._waiting = 0

    def install(self) -> StopRequest:
        """Install the handlers (a no-op outside the main thread); nested installs share the request."""
        import signal as _signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return self
        self._depth += 1
        if self._depth > 1:
            return self
        self.signal = None
        for sig in (_signal.SIGINT, _signal.SIGTERM):
            old = _signal.getsignal(sig)
            if old is _signal.SIG_IGN or old is None:
                continue
            self._old[sig] = old
            _signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        import signal as _signal

        name = _signal.Signals(signum).name
        if self.signal == name:
            raise KeyboardInterrupt(name)
        self.signal = name
        if self._waiting:
            raise interrupt(name)

    def check(self) -> None:
        """Raise the interrupt a signal asked for (:func:`interrupt`), if one came; call it where stopping is safe."""
        if self._depth and self.signal is not None:
            raise interrupt(self.signal)

    def take(self) -> str | None:
        """The signal asked for, cleared: for a block that finishes its work (a save) and reports the signal itself."""
        name, self.signal = self.signal, None
        return name

    @contextlib.contextmanager
    def waiting(self) -> Iterator[None]:
        """A blocking wait (for a worker's result) that a signal ends at once: nothing in it is half-done."""
        self._waiting += 1
        try:
            self.check()  # after the increment: a signal that lands between the two raises in the handler
            yield
        finally:
            self._waiting -= 1

    def detach(self) -> None:
        """In a forked pool worker: forget the parent's request; installs there change no handler (SIGTERM kills)."""
        self._old, self._depth, self.signal = {}, 1, None

    def restore(self) -> None:
        """Undo one :meth:`install`; the outermost puts the earlier handlers back."""
        import signal as _signal
        import threading

        if threading.current_thread() is not threading.main_thread() or self._depth == 0:
            return
        self._depth -= 1
        if self._depth:
            return
        old, self._old = self._old, {}
        for sig, handler in old.items():
            _signal.signal(sig, handler)
        self.signal = None

    def __enter__(self) -> StopRequest:
        return self.install()

    def __exit__(self, exc_type: object, *exc: object) -> None:
        pending = self.signal if self._depth == 1 and exc_type is None else None
        self.restore()
        if pending is not None:  # a signal that came after the last check point: it is not dropped
            raise interrupt(pending)


def interrupt(name: str) -> KeyboardInterrupt:
    """The exception a stop request raises: :class:`~fnftsm.errors.Terminated` (SIGTERM) or ``KeyboardInterrupt``."""
    return Terminated(name) if name == "SIGTERM" else KeyboardInterrupt(name)


#: The stop request of the run in progress (one per process: runs in one thread do not nest).
STOP = StopRequest()


def die_with_parent(parent_pid: int | None = None) -> None:
    """Make the calling (child) process receive SIGKILL when its parent dies, whatever kills the parent.

    Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes; elsewhere a no-op. Call it first thing
    in a child (a pool initializer, ``Popen(preexec_fn=...)``). When ``parent_pid`` is given and the
    parent is already gone (it died before this call), the child exits at once.
    """
    import ctypes
    import signal as _signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(_signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)

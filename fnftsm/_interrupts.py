"""Process signals: SIGINT and SIGTERM as a stop request read by the running loop; children that die with the parent."""

from __future__ import annotations

import os
from typing import Any

__all__ = ["STOP", "StopRequest", "die_with_parent"]


class StopRequest:
    """SIGINT and SIGTERM turned into a request that the sampled loop reads once per control period.

    While installed (main thread only; elsewhere nothing changes), the first SIGINT or SIGTERM
    sets :attr:`signal` and the loop stops at the end of the current step, keeping every sample
    so far; a second one of the same signal raises ``KeyboardInterrupt`` at once. A signal that was
    ignored (``SIG_IGN``, e.g. under ``nohup``) stays ignored. :meth:`restore` puts the earlier
    handlers back.
    """

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict[int, Any] = {}

    def install(self) -> StopRequest:
        """Install the handlers (a no-op outside the main thread)."""
        import signal as _signal
        import threading

        self.signal = None
        if threading.current_thread() is not threading.main_thread():
            return self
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

    def restore(self) -> None:
        """Put the earlier handlers back (idempotent)."""
        import signal as _signal

        old, self._old = self._old, {}
        for sig, handler in old.items():
            _signal.signal(sig, handler)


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

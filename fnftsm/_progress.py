"""One progress report for every long-running call: simulations (steps), studies (cases), tuning (trials).

A tqdm bar on stderr when tqdm is installed; otherwise a plain line on stdout at every tenth of the
total (``"simulate method1: 10 % (6000/60001 steps)"``; with unit ``"%"``, ``"simulate ...: 10 %"``).
Disabled, it does nothing.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Progress"]


class Progress:
    """Progress of ``total`` units (``unit``: "step", "case", "trial"), starting at ``initial``.

    Args:
        total: the count at completion.
        enabled: False makes every method a no-op (nothing is imported).
        desc: the label in front of the bar or line.
        unit: what is counted, singular ("step"), or "%" for a percentage of ``total = 100``.
        initial: units already done (a resumed study).
    """

    def __init__(self, total: int, enabled: bool, desc: str, unit: str, initial: int = 0) -> None:
        self.total, self.enabled, self.desc, self.unit = int(total), enabled, desc, unit
        self.done = int(initial)
        self.next_pct = 10 * (100 * self.done // max(1, self.total) // 10 + 1)
        self.bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                pass
            else:
                self.bar = tqdm(total=self.total, initial=self.done, desc=desc, unit=unit, mininterval=0.5)

    def update(self, n: int = 1) -> None:
        """``n`` more units done."""
        self.set(self.done + n)

    def set(self, done: int) -> None:
        """``done`` units done in all."""
        self.done = int(done)
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(self.done - self.bar.n)  # redraws at most every mininterval
            return
        pct = min(100, 100 * self.done // max(1, self.total)) // 10 * 10  # the last tenth reached
        if pct >= self.next_pct:
            count = "" if self.unit == "%" else f" ({self.done}/{self.total} {self.unit}s)"
            print(f"{self.desc}: {pct} %{count}", flush=True)
            self.next_pct = pct + 10

    def close(self) -> None:
        """Close the bar (the plain lines need nothing)."""
        if self.bar is not None:
            self.bar.close()

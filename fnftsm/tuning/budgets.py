"""Effort budgets of a comparison: every method of a robot is compared at the same absolute effort levels.

A budget is an upper bound on one effort metric (an objective of :data:`fnftsm.tuning.OBJECTIVES`):
``chattering`` (torque variation per second), ``effort`` (RMS torque), ``peak_torque`` or ``saturation``.
``--budget chattering=auto`` (the default) derives the levels from the methods' default gains on the
robot's tuning plants: the lowest default level, the highest, and levels spaced geometrically between
them (linearly for ``saturation``, which may be 0); ``--budget chattering=1e3,5e3,2e4`` gives them.

Auto levels are rounded *up* to three significant digits, so each method's default gains stay within
the budget their own value defined. On held-out cases a tuned row holds its budget within
:data:`HELDOUT_TOLERANCE` (the held-out median against the bound; the tuning plants are few).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from fnftsm.errors import ParameterError

__all__ = ["BUDGET_METRICS", "HELDOUT_TOLERANCE", "Budget", "BudgetSpec", "auto_levels", "parse_budget"]

#: Budget metric -> whether its levels are spaced (and its fronts drawn) on a log scale.
BUDGET_METRICS: dict[str, bool] = {"chattering": True, "effort": True, "peak_torque": True, "saturation": False}

#: Relative tolerance of a budget on held-out data: a tuned row holds its budget B when its held-out
#: median is at most ``B * (1 + HELDOUT_TOLERANCE)`` (saturation: ``B + HELDOUT_TOLERANCE / 10``).
#: Chosen from the spread of the metric between the K tuning plants and the held-out plants
#: (``docs/compare.md``).
HELDOUT_TOLERANCE = 0.10


@dataclass(frozen=True)
class Budget:
    """One budget: ``metric <= value``."""

    metric: str
    value: float

    @property
    def constraint(self) -> str:
        """The tuning constraint text, ``"chattering<=5000"``."""
        return f"{self.metric}<={self.value:.17g}"

    @property
    def label(self) -> str:
        """A short label, ``"chattering <= 5e+03"``."""
        return f"{self.metric} <= {self.value:.3g}"

    def to_dict(self) -> dict[str, object]:
        """JSON form (a ``compare.json`` row's ``"budget"``)."""
        return {"metric": self.metric, "value": self.value}

    def bound(self) -> float:
        """The largest held-out median that still holds this budget (see :data:`HELDOUT_TOLERANCE`)."""
        if self.metric == "saturation":
            return self.value + HELDOUT_TOLERANCE / 10.0
        return self.value * (1.0 + HELDOUT_TOLERANCE)

    def holds(self, heldout_median: float | None) -> bool | None:
        """Whether a held-out median holds this budget within the tolerance (None without a value)."""
        if heldout_median is None or not math.isfinite(heldout_median):
            return None
        return bool(heldout_median <= self.bound())


@dataclass(frozen=True)
class BudgetSpec:
    """A parsed ``--budget``: the metric and its levels, or None for ``auto`` (``levels`` of them)."""

    metric: str
    values: tuple[float, ...] | None = None
    levels: int = 3

    def text(self) -> str:
        """The canonical text (stored with a comparison)."""
        if self.values is None:
            return f"{self.metric}=auto" + ("" if self.levels == 3 else f":{self.levels}")
        return f"{self.metric}=" + ",".join(f"{v:.17g}" for v in self.values)

    def budgets(self, defaults: Iterable[float | None] = ()) -> list[Budget]:
        """The budgets: the given levels, or the auto levels of the methods' default values."""
        if self.values is not None:
            return [Budget(self.metric, v) for v in self.values]
        return [Budget(self.metric, v) for v in auto_levels(defaults, self.levels, log=BUDGET_METRICS[self.metric])]


def parse_budget(text: str) -> BudgetSpec:
    """Parse ``"chattering=auto"``, ``"chattering=auto:5"`` (5 levels) or ``"effort=20,40,80"``."""
    metric, sep, rest = str(text).partition("=")
    metric, rest = metric.strip(), rest.strip()
    valid = ", ".join(BUDGET_METRICS)
    if metric not in BUDGET_METRICS:
        raise ParameterError(
            f"budget metric {metric!r} is unknown; valid budget metrics: {valid} (e.g. --budget chattering=auto)"
        )
    if not sep or not rest:
        raise ParameterError(
            f"budget {text!r} needs levels: '{metric}=auto' (from the default gains) or '{metric}=1e3,5e3,2e4'"
        )
    if rest == "auto" or rest.startswith("auto:"):
        levels = 3
        if rest.startswith("auto:"):
            try:
                levels = int(rest[5:])
            except ValueError:
                levels = 0
            if not 1 <= levels <= 9:
                raise ParameterError(f"budget {text!r}: auto:N needs an integer N from 1 to 9 (default 3 levels)")
        return BudgetSpec(metric, None, levels)
    values = []
    for item in rest.split(","):
        try:
            v = float(item)
        except ValueError:
            raise ParameterError(
                f"budget {text!r}: level {item.strip()!r} is not a number; give '{metric}=auto' or numbers, "
                f"e.g. '{metric}=1e3,5e3'"
            ) from None
        if not math.isfinite(v) or v < 0:
            raise ParameterError(f"budget {text!r}: level {item.strip()!r} must be a finite number >= 0")
        values.append(v)
    if len(set(values)) != len(values):
        raise ParameterError(f"budget {text!r} names a level twice")
    if len(values) > 9:
        raise ParameterError(f"budget {text!r} has {len(values)} levels; at most 9 (each one is a tuning target)")
    return BudgetSpec(metric, tuple(sorted(values)), len(values))


def _round_up(x: float, digits: int = 3) -> float:
    if x <= 0:
        return 0.0
    e = math.floor(math.log10(x)) - (digits - 1)
    return float(math.ceil(round(x / 10.0**e, 9)) * 10.0**e)


def auto_levels(defaults: Iterable[float | None], levels: int = 3, *, log: bool = True) -> list[float]:
    """Budget levels from the methods' default values: lowest, highest and ``levels - 2`` between.

    Values that are None or not finite (default gains that diverged, or are outside the space) are
    ignored. Spacing is geometric on ``log`` metrics with a positive lowest value, linear otherwise.
    Levels are rounded up to 3 significant digits and made unique (equal defaults give one level).
    """
    vals = sorted(float(v) for v in defaults if v is not None and math.isfinite(float(v)) and float(v) >= 0)
    if not vals:
        raise ParameterError(
            "budget 'auto' needs at least one method whose default gains run on the tuning plants; give the "
            "levels instead, e.g. --budget chattering=1e3,5e3"
        )
    lo, hi = vals[0], vals[-1]
    if levels == 1 or lo == hi:
        grid: Sequence[float] = [hi]
    elif log and lo > 0:
        grid = np.geomspace(lo, hi, levels).tolist()
    else:
        grid = np.linspace(lo, hi, levels).tolist()
    out: list[float] = []
    for g in grid:
        r = _round_up(float(g))
        if r not in out:
            out.append(r)
    return out

"""Paired statistics of a comparison cell: ranks, bootstrap intervals of ratios of medians, Wilcoxon p-values.

A *cell* is one (robot, budget) of a comparison: every method's gains evaluated on the **same** held-out
cases (plant and noise seeds), so the per-case values of two methods are paired. For each method the
value of a case is the objective's worst-joint value (``rmse`` after t0 by default); a diverged case
counts as the objective's penalty (:data:`fnftsm.tuning.OBJECTIVES`), so a method that diverges often
cannot win on its remaining cases.

:func:`cell_verdicts` ranks the methods by their held-out median and compares the best with every
other one:

- the bootstrap 95 % confidence interval of the ratio ``median(other) / median(best)``, resampling the
  paired cases (``scipy.stats.bootstrap``, ``paired=True``, percentile intervals, seeded);
- the two-sided paired Wilcoxon signed-rank p-value of ``log(other) - log(best)``
  (``scipy.stats.wilcoxon``; 1 when every difference is zero).

A method whose interval lies above 1 is ``"worse"``; one whose interval contains 1 is ``"tied"`` with the
best. The best method is ``"best"`` only when every other method is worse; otherwise it is ``"tied"``
and the cell names the methods it is tied with. The verdict rests on the interval; the p-value is
reported beside it (the two agree in most cells, see ``docs/compare.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fnftsm.errors import ParameterError

__all__ = ["VERDICTS", "CellVerdict", "cell_verdicts", "ratio_of_medians_ci", "wilcoxon_p"]

#: The verdicts of a method in a cell.
VERDICTS = ("best", "tied", "worse")

#: Bootstrap resamples of an interval: the percentile interval's endpoints move by well under 1 % between
#: seeds at this count on 16 paired cases.
N_RESAMPLES = 9999


def _paired(a: ArrayLike, b: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.ndim != 1 or x.shape != y.shape or x.size < 2:
        raise ParameterError(
            f"paired statistics need two 1-D samples of the same length >= 2 (the same held-out cases), got "
            f"shapes {x.shape} and {y.shape}; evaluate both on the same --heldout >= 2 cases"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(x > 0) and np.all(y > 0)):
        raise ParameterError(
            "paired statistics need finite positive values (a diverged case counts as the objective's penalty)"
        )
    return x, y


def _median_ratio(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.asarray(np.median(x, axis=axis) / np.median(y, axis=axis))


def ratio_of_medians_ci(
    a: ArrayLike,
    b: ArrayLike,
    *,
    confidence: float = 0.95,
    seed: int = 0,
    n_resamples: int = N_RESAMPLES,
) -> tuple[float, float]:
    """Bootstrap interval of ``median(a) / median(b)`` over paired cases (``scipy.stats.bootstrap``).

    The cases are resampled together (``paired=True``: case i of ``a`` and of ``b`` ran on the same plant
    and noise seeds); the interval is the percentile interval (the BCa interval is undefined on the
    degenerate resamples that equal gains give), from ``numpy.random.default_rng(seed)``.
    """
    from scipy import stats

    x, y = _paired(a, b)
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence = {confidence!r} must lie in (0, 1), e.g. 0.95")
    if np.array_equal(x, y):
        return 1.0, 1.0
    res = stats.bootstrap(
        (x, y),
        _median_ratio,
        paired=True,
        vectorized=True,
        n_resamples=int(n_resamples),
        confidence_level=confidence,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return float(ci.low), float(ci.high)


def wilcoxon_p(a: ArrayLike, b: ArrayLike) -> float:
    """Two-sided paired Wilcoxon signed-rank p-value of ``log(a) - log(b)`` (``scipy.stats.wilcoxon``).

    1.0 when every paired difference is zero (the test is undefined there: nothing differs).
    """
    from scipy import stats

    x, y = _paired(a, b)
    d = np.log(x) - np.log(y)
    if not np.any(d != 0.0):
        return 1.0
    return float(stats.wilcoxon(np.log(x), np.log(y)).pvalue)


@dataclass(frozen=True)
class CellVerdict:
    """One method's standing in a cell.

    Attributes:
        rank: 1 for the lowest held-out median (ties in the median broken by the order given).
        median: the held-out median of the per-case values.
        ci95_ratio_to_best: interval of ``median / median(best)``; ``(1, 1)`` for the best itself.
        p_value: paired Wilcoxon p-value against the best (None for the best itself).
        verdict: ``"best"``, ``"tied"`` or ``"worse"``.
        tied_with: the other methods this one is tied with (for the best: those whose interval contains 1;
            for a tied method: the best).
    """

    rank: int
    median: float
    ci95_ratio_to_best: tuple[float, float]
    p_value: float | None
    verdict: str
    tied_with: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``compare.json`` row fields)."""
        return {
            "rank": self.rank,
            "median": self.median,
            "ci95_ratio_to_best": list(self.ci95_ratio_to_best),
            "p_value": self.p_value,
            "verdict": self.verdict,
            "tied_with": list(self.tied_with),
        }


def cell_verdicts(
    values: Mapping[str, ArrayLike], *, confidence: float = 0.95, seed: int = 0
) -> dict[str, CellVerdict]:
    """Rank the methods of one cell and call each ``best``, ``tied`` or ``worse`` (see the module docstring).

    Args:
        values: method -> its per-case values on the cell's held-out cases (the same cases, in the same
            order, for every method; lower is better).
        confidence: level of the bootstrap intervals.
        seed: seed of the bootstrap resampling (each comparison gets its own stream from it).

    Returns:
        method -> :class:`CellVerdict`, in rank order.
    """
    if not values:
        raise ParameterError("a cell needs at least one method with held-out values")
    arrays = {m: np.asarray(v, dtype=float) for m, v in values.items()}
    if len(arrays) == 1:
        ((m, v),) = arrays.items()
        return {m: CellVerdict(1, float(np.median(v)), (1.0, 1.0), None, "best", ())}
    lengths = {v.shape for v in arrays.values()}
    if len(lengths) != 1:
        raise ParameterError(
            f"the methods of a cell were evaluated on different numbers of cases ({sorted(lengths)}); every "
            "method of a cell must run on the same held-out cases"
        )
    order = sorted(arrays, key=lambda m: (float(np.median(arrays[m])), list(arrays).index(m)))
    best = order[0]
    stats: dict[str, tuple[tuple[float, float], float]] = {}
    for i, m in enumerate(order[1:], start=1):
        ci = ratio_of_medians_ci(
            arrays[m],
            arrays[best],
            confidence=confidence,
            seed=int(np.random.SeedSequence((seed, i)).generate_state(1)[0]),
        )
        stats[m] = (ci, wilcoxon_p(arrays[m], arrays[best]))
    tied = tuple(m for m in order[1:] if stats[m][0][0] <= 1.0)
    out = {best: CellVerdict(1, float(np.median(arrays[best])), (1.0, 1.0), None, "tied" if tied else "best", tied)}
    for rank, m in enumerate(order[1:], start=2):
        ci, p = stats[m]
        verdict = "tied" if m in tied else "worse"
        out[m] = CellVerdict(rank, float(np.median(arrays[m])), ci, p, verdict, (best,) if verdict == "tied" else ())
    return out


def cell_summary(verdicts: Mapping[str, CellVerdict]) -> str:
    """One line for a cell: ``"bl_smc best"``, ``"tied: bl_smc, method1"``."""
    if not verdicts:
        return "no method"
    best = next(m for m, v in verdicts.items() if v.rank == 1)
    v = verdicts[best]
    if v.verdict == "best":
        return f"{best} best"
    return "tied: " + ", ".join((best, *v.tied_with))

"""The numbers figures draw: decimated curves, Pareto fronts, tuning trials, importances.

Nothing here plots; :mod:`fnftsm.figures.runs` and :mod:`fnftsm.figures.studies` draw what it returns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Trials",
    "envelope",
    "minmax_decimate",
    "param_importances",
    "pareto_mask",
    "parse_trials",
]

FloatArray = NDArray[np.float64]

#: Columns of a trials CSV that may say why a trial failed or was infeasible (the first present is shown).


def minmax_decimate(t: FloatArray, y: FloatArray, max_points: int) -> tuple[FloatArray, FloatArray]:
    """At most ``max_points`` samples of ``y(t)`` keeping each bin's minimum and maximum, in time order.

    A line drawn through them covers the same band as the full signal (chattering stays visible),
    at a size that does not grow with the run's length.
    """
    n = t.size
    if n <= max_points:
        return t, y
    bins = max(1, max_points // 2)
    size = math.ceil(n / bins)
    pad = bins * size - n
    yy = np.concatenate([y, np.full(pad, y[-1])]).reshape(bins, size)
    base = np.arange(bins) * size
    i_min = base + np.argmin(yy, axis=1)
    i_max = base + np.argmax(yy, axis=1)
    idx = np.unique(np.concatenate([[0], np.minimum(i_min, n - 1), np.minimum(i_max, n - 1), [n - 1]]))
    return t[idx], y[idx]


def envelope(t: FloatArray, y: FloatArray, max_points: int) -> tuple[FloatArray, FloatArray]:
    """The upper envelope of ``y(t)``: its maximum over ``max_points`` consecutive bins (time of each bin's start).

    Drawn on a log scale, the maximum of |e| per bin shows how large the error is without the dips
    to zero at every sign change.
    """
    n = t.size
    if n <= max_points:
        return t, y
    size = math.ceil(n / max_points)
    bins = math.ceil(n / size)
    pad = bins * size - n
    yy = np.concatenate([y, np.full(pad, -np.inf)]).reshape(bins, size)
    return t[::size][:bins], yy.max(axis=1)


def pareto_mask(x: FloatArray, y: FloatArray) -> NDArray[np.bool_]:
    """Points not dominated by another (both coordinates minimised); NaN points are never on the front."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    mask = np.zeros(x.size, dtype=bool)
    idx = np.flatnonzero(ok)
    order = idx[np.lexsort((y[idx], x[idx]))]
    best = math.inf
    for i in order:
        if y[i] < best:
            mask[i] = True
            best = y[i]
    return mask


def _number(text: str | None) -> float:
    if text is None or text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


@dataclass
class Trials:
    """The trials of a tuning study, read from its ``trials.csv`` (:func:`parse_trials`).

    Attributes:
        number: trial numbers, shape (n,).
        state: trial states, upper case (``COMPLETE``, ``INFEASIBLE``, ``INTERRUPTED``, ``RUNNING``).
        objectives: the names of the values (best.json's ``tuning.values``).
        values: objective values, shape (n, n_objectives); NaN where a trial has none.
        params: parameter columns by name, as text.
        reason: per trial, why it was infeasible or where a case diverged ("" when neither).
    """

    number: NDArray[np.int64]
    state: list[str]
    objectives: list[str]
    values: FloatArray
    params: dict[str, list[str]]
    reason: list[str]

    @property
    def complete(self) -> NDArray[np.bool_]:
        """Trials that finished with finite objective values."""
        ok = np.array([s.upper() == "COMPLETE" for s in self.state], dtype=bool)
        return ok & np.all(np.isfinite(self.values), axis=1)


def parse_trials(rows: list[dict[str, str]], objectives: Sequence[str], params: Sequence[str]) -> Trials:
    """Read the rows of a ``trials.csv`` (``csv.DictReader``) into :class:`Trials`.

    The layout is :func:`fnftsm.tuning.outputs.write_trials_csv`'s: ``number``, ``state``
    (``complete``, ``infeasible``, ``interrupted``, ``running``), one column per value, one per
    parameter, then ``diverged_cases``, ``divergence``, ``reason`` (why a sample was infeasible) and
    ``duration_s``.

    Args:
        rows: the CSV rows.
        objectives: the value columns (``best.json``'s ``tuning.values``).
        params: the parameter columns (``best.json``'s ``tuning.space_params``).
    """
    number = np.array(
        [int(_number(r.get("number")) if r.get("number") else i) for i, r in enumerate(rows)], dtype=np.int64
    )
    values = np.array([[_number(r.get(c)) for c in objectives] for r in rows], dtype=float).reshape(
        len(rows), len(objectives)
    )
    state = [(r.get("state") or "complete").upper() for r in rows]
    reason = []
    for r in rows:
        texts = [str(r.get(c) or "") for c in ("reason", "divergence")]
        texts = [x for x in texts if x and x.lower() not in {"nan", "none"}]
        reason.append(texts[0] if texts else "")
    par = {c: [r.get(c) or "" for r in rows] for c in params}
    return Trials(number, state, list(objectives), values, par, reason)


def _numeric(texts: list[str]) -> FloatArray | None:
    vals = np.array([_number(x) for x in texts], dtype=float)
    known = [x for x in texts if x != ""]
    if known and all(math.isfinite(_number(x)) for x in known):
        return vals
    return None


def param_importances(trials: Trials, objective: int = 0) -> list[tuple[str, float, str]]:
    """How strongly each parameter goes with the objective over the complete trials, strongest first.

    Numeric parameters: the absolute Spearman rank correlation |rho| between the parameter and the
    objective. Categorical ones: the correlation ratio eta of the objective's ranks between the
    categories. Both lie in [0, 1]; 0 for a constant parameter. This is a sensitivity over the trials
    the sampler chose, not a variance decomposition (Optuna's fANOVA needs the study itself).

    Returns:
        ``(name, importance, measure)`` with measure ``"|rho|"`` or ``"eta"``.
    """
    from scipy.stats import rankdata, spearmanr

    ok = trials.complete
    if ok.sum() < 3:
        return []
    y = trials.values[ok, objective]
    out: list[tuple[str, float, str]] = []
    for name, texts in trials.params.items():
        sel = [t for t, k in zip(texts, ok, strict=True) if k]
        x = _numeric(sel)
        if x is not None:
            good = np.isfinite(x)
            if good.sum() < 3 or np.ptp(x[good]) == 0:
                out.append((name, 0.0, "|rho|"))
                continue
            rho = float(spearmanr(x[good], y[good]).statistic)
            out.append((name, abs(rho) if math.isfinite(rho) else 0.0, "|rho|"))
        else:
            r = rankdata(y)
            groups: dict[str, list[float]] = {}
            for label, rank in zip(sel, r, strict=True):
                groups.setdefault(label, []).append(rank)
            total = float(np.sum((r - r.mean()) ** 2))
            between = sum(len(g) * (np.mean(g) - r.mean()) ** 2 for g in groups.values())
            out.append((name, math.sqrt(between / total) if total > 0 else 0.0, "eta"))
    out.sort(key=lambda item: -item[1])
    return out


def running_best(values: FloatArray, complete: NDArray[np.bool_], minimize: bool = True) -> FloatArray:
    """Best objective value so far after each trial (NaN until the first complete trial)."""
    v = np.where(complete, values, np.inf if minimize else -np.inf)
    best = np.minimum.accumulate(v) if minimize else np.maximum.accumulate(v)
    return np.where(np.isfinite(best), best, np.nan)


def as_float(x: Any) -> float:
    """A JSON number as a float (None and non-numbers become NaN)."""
    if isinstance(x, bool) or x is None:
        return math.nan
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan

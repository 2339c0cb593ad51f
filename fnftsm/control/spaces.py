"""Parameter spaces of controller factories: ranges (log or linear, real or integer) and choices.

A :class:`ParameterSpace` is what a tuner draws from (``suggest`` with an Optuna trial), what a user
narrows or extends, and what checks a given point; :mod:`fnftsm.control.registry` declares one per
controller.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from fnftsm.errors import ParameterError

__all__ = ["Param", "ParameterSpace", "odd_pairs", "split_pq"]


@dataclass(frozen=True)
class Param:
    """One tunable parameter: a range ``[low, high]`` (log or linear, real or integer) or a choice.

    Args:
        name: the name in the space (a factory keyword, or a name that :attr:`expand` maps to keywords).
        low: lower bound (ranges).
        high: upper bound (ranges), > low.
        log: sample the range on a logarithmic scale (needs low > 0).
        integer: integer values.
        choices: the values of a categorical parameter (str, int, float or bool), instead of a range.
        expand: turns a value into factory keywords (e.g. ``"3/5"`` -> ``{"p": 3, "q": 5}``); default
            ``{name: value}``.
    """

    name: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple[Any, ...] | None = None
    expand: Callable[[Any], dict[str, Any]] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.choices is not None:
            if self.low is not None or self.high is not None:
                raise ParameterError(f"parameter {self.name!r}: give either choices or low/high, not both")
            if len(self.choices) == 0:
                raise ParameterError(f"parameter {self.name!r}: choices must not be empty")
            object.__setattr__(self, "choices", tuple(self.choices))
            return
        if self.low is None or self.high is None:
            raise ParameterError(f"parameter {self.name!r} needs low and high (a range) or choices")
        low, high = float(self.low), float(self.high)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ParameterError(f"parameter {self.name!r}: range [{low!r}, {high!r}] must be finite with low < high")
        if self.log and low <= 0:
            raise ParameterError(f"parameter {self.name!r}: a log range needs low > 0 (got low = {low!r})")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    def contains(self, value: Any) -> bool:
        """Whether ``value`` lies in this parameter's range or choices."""
        if self.choices is not None:
            return value in self.choices
        try:
            x = float(value)
        except (TypeError, ValueError):
            return False
        assert self.low is not None and self.high is not None  # set by __post_init__ for ranges
        if self.integer and x != int(x):
            return False
        return self.low <= x <= self.high

    def suggest(self, trial: Any) -> Any:
        """Draw a value from an Optuna trial."""
        if self.choices is not None:
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.integer:
            return trial.suggest_int(self.name, int(self.low or 0), int(self.high or 0), log=self.log)
        return trial.suggest_float(self.name, self.low, self.high, log=self.log)

    def kwargs(self, value: Any) -> dict[str, Any]:
        """The factory keywords for ``value``."""
        return self.expand(value) if self.expand is not None else {self.name: value}

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly description (what a study stores to recognise its space)."""
        if self.choices is not None:
            return {"name": self.name, "choices": list(self.choices)}
        return {"name": self.name, "low": self.low, "high": self.high, "log": self.log, "integer": self.integer}


@dataclass(frozen=True)
class ParameterSpace:
    """An ordered set of :class:`Param`; narrow it, extend it, draw from it, check values against it."""

    params: tuple[Param, ...] = ()

    def __post_init__(self) -> None:
        names = [p.name for p in self.params]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ParameterError(f"parameter space has duplicate name(s) {', '.join(dup)}")

    @property
    def names(self) -> list[str]:
        """Parameter names, in order."""
        return [p.name for p in self.params]

    def __getitem__(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise ParameterError(f"parameter {name!r} is not in the space; its parameters: {', '.join(self.names)}")

    def narrowed(self, **bounds: Any) -> ParameterSpace:
        """A copy with some ranges or choices replaced: ``narrowed(kp=(100, 900), pq=["3/5"])``.

        A range must lie inside the current one and a choice list must be a subset of the current
        choices (use :meth:`extended` to widen). A single number fixes the parameter (a one-value choice).
        """
        out = list(self.params)
        for name, value in bounds.items():
            cur = self[name]
            idx = out.index(cur)
            if (
                cur.choices is not None
                or not isinstance(value, tuple | list)
                or len(value) != 2
                or isinstance(value[0], str)
            ):
                vals = tuple(value) if isinstance(value, tuple | list) else (value,)
                bad = [v for v in vals if not cur.contains(v)]
                if bad:
                    raise ParameterError(f"{name} = {bad!r} is outside the space's {cur.to_dict()}")
                out[idx] = Param(name, choices=vals, expand=cur.expand)
                continue
            low, high = float(value[0]), float(value[1])
            assert cur.low is not None and cur.high is not None
            if not (cur.low <= low < high <= cur.high):
                raise ParameterError(
                    f"narrowing {name} to [{low!r}, {high!r}] must stay inside its range [{cur.low!r}, {cur.high!r}] "
                    "with low < high; use extended() to widen a range"
                )
            out[idx] = replace(cur, low=low, high=high)
        return ParameterSpace(tuple(out))

    def extended(self, *params: Param) -> ParameterSpace:
        """A copy with parameters added, or replaced when the name exists (this may widen a range)."""
        out = list(self.params)
        for p in params:
            names = [q.name for q in out]
            if p.name in names:
                out[names.index(p.name)] = p
            else:
                out.append(p)
        return ParameterSpace(tuple(out))

    def without(self, *names: str) -> ParameterSpace:
        """A copy without these parameters (they keep the factory's defaults)."""
        for n in names:
            self[n]
        return ParameterSpace(tuple(p for p in self.params if p.name not in names))

    def suggest(self, trial: Any) -> dict[str, Any]:
        """Draw every parameter from an Optuna trial: ``{name: value}`` in space names."""
        return {p.name: p.suggest(trial) for p in self.params}

    def kwargs(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Factory keywords for a point given in space names (``pq`` -> ``p``, ``q``)."""
        out: dict[str, Any] = {}
        for name, value in values.items():
            out.update(self[name].kwargs(value))
        return out

    def check(self, values: Mapping[str, Any]) -> None:
        """Raise :class:`ParameterError` naming any value that is unknown to the space or outside it."""
        for name, value in values.items():
            p = self[name]
            if not p.contains(value):
                raise ParameterError(f"{name} = {value!r} is outside its space {p.to_dict()}")

    def to_dict(self) -> list[dict[str, Any]]:
        """JSON-friendly description."""
        return [p.to_dict() for p in self.params]


def odd_pairs(max_odd: int = 15) -> tuple[str, ...]:
    """The pairs ``"p/q"`` of positive odd integers with 1 < q/p < 2 and q <= max_odd (eq. 12)."""
    odds = range(1, max_odd + 1, 2)
    return tuple(f"{p}/{q}" for p in odds for q in odds if 1 < q / p < 2)


def split_pq(value: Any) -> dict[str, Any]:
    """``"3/5"`` -> ``{"p": 3, "q": 5}``: the odd pair of the terminal term of eq. (12)."""
    try:
        p, q = (int(x) for x in str(value).split("/"))
    except ValueError as exc:
        raise ParameterError(f"pq = {value!r} must be written 'p/q' with odd integers, e.g. '3/5'") from exc
    return {"p": p, "q": q}

"""Abstract base of the online fractional-derivative operators.

An operator is built for a fixed order, sampling period and number of channels; it is fed one
sample per call (``step(x)`` at sample n = 0, 1, 2, ..., time t_n = n dt) and returns the
fractional derivative of the sampled signal at t_n. Every operator has the same small state
interface: ``reset()``, ``snapshot()`` / ``restore(state)``.
"""

from __future__ import annotations

import abc
import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fnftsm._validation import positive_scalar
from fnftsm.errors import NonFiniteError, ParameterError, ShapeError

FloatArray = NDArray[np.float64]

SEMANTICS = ("caputo", "rl")

#: Recursive operators zero their states below ``SUBNORMAL`` every ``FLUSH_EVERY`` samples: a decaying
#: state reaches the subnormal range, where arithmetic is 10-50x slower, and contributes nothing there.
FLUSH_EVERY = 4096
SUBNORMAL = 1e-290


def check_order(order: Any, scheme: str) -> float:
    """Return ``order`` as a float in (0, 1), or raise a :class:`ParameterError` naming the scheme."""
    try:
        a = float(order)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"order = {order!r} must be a number in (0, 1)") from exc
    if not (0.0 < a < 1.0):
        raise ParameterError(
            f"order = {order!r} is outside (0, 1), the orders scheme {scheme!r} supports; "
            "for an order r in (1, 2) differentiate once more, e.g. D^r f = D^(r-1) f'"
        )
    return a


def check_channels(channels: Any) -> int:
    """Return ``channels`` as a positive int, or raise a :class:`ParameterError`."""
    if isinstance(channels, bool) or not isinstance(channels, (int, np.integer)) or channels < 1:
        raise ParameterError(
            f"channels = {channels!r} must be a positive integer (one channel per signal, e.g. per joint)"
        )
    return int(channels)


def check_capacity(capacity: Any) -> int:
    """Return the initial history length of a full-memory operator as a positive int, or raise."""
    if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) or capacity < 1:
        raise ParameterError(f"capacity = {capacity!r} must be a positive integer (initial history length)")
    return int(capacity)


def grown_capacity(capacity: int, need: int) -> int:
    """The smallest ``capacity * 2^k`` (k >= 0) that holds ``need`` samples: how full-memory histories grow."""
    cap = max(capacity, 1)
    while cap < need:
        cap *= 2
    return cap


def check_semantics(semantics: Any) -> str:
    """Return ``semantics`` lower-cased if it is 'caputo' or 'rl', else raise :class:`ParameterError`."""
    s = str(semantics).lower() if isinstance(semantics, str) else semantics
    if s not in SEMANTICS:
        raise ParameterError(
            f"semantics = {semantics!r} is unknown; valid values: 'caputo' (derivative of f - f(0)) "
            "or 'rl' (Riemann-Liouville, what Grünwald-Letnikov and filters started at rest compute)"
        )
    return str(s)


def check_dt(dt: Any) -> float:
    """Return the sampling period as a positive finite float, or raise :class:`ParameterError`."""
    return positive_scalar("dt", dt, "[s] (sampling period)")


class FractionalOperator(abc.ABC):
    """Online fractional derivative D^order of ``channels`` sampled signals.

    Subclasses implement :meth:`step_unchecked`, :meth:`reset`, :attr:`gain` and the state
    accessors ``_get_state`` / ``_set_state``. The output at sample n is linear in the samples
    x_0..x_n; :attr:`gain` is the weight of the newest sample x_n in y_n, which is what the
    sampled-data stability check of a controller needs (per-step loop factor dt * a * gain).

    Semantics: "caputo" is the Caputo derivative (of x - x(0)); "rl" is the Riemann-Liouville
    derivative of the raw signal, D_RL x = D_C x + x(0) t^-order / Gamma(1 - order), infinite at
    t = 0. At sample 0 every "rl" operator returns ``gain * x_0`` (the value Grünwald-Letnikov
    gives, with each scheme's own gain) and "caputo" returns 0.

    Args:
        order: derivative order, 0 < order < 1 [-].
        dt: sampling period [s].
        channels: number of independent signals fed per step.
        semantics: "caputo" or "rl".
    """

    scheme: ClassVar[str] = ""
    #: the methods an operator's compiled function replaces (:func:`~fnftsm._compiled.compiled_part`)
    compiled_methods: ClassVar[tuple[str, ...]] = ("step_unchecked", "reset")

    def __init__(self, order: float, dt: float, *, channels: int = 1, semantics: str = "caputo") -> None:
        self._order = check_order(order, self.scheme)
        self._dt = check_dt(dt)
        self._channels = check_channels(channels)
        self._semantics = check_semantics(semantics)
        self._rl = self._semantics == "rl"
        self._shape = (self._channels,)
        # x.dot(1e-150) is finite for finite x (no overflow below 1e158 channels) and inf or NaN
        # otherwise: a finiteness check for the price of one small dot product (x.dot(0) would
        # warn on inf * 0).
        self._tiny = np.full(self._channels, 1e-150)
        self._n = 0

    # --- read-only configuration -------------------------------------------------------------
    @property
    def order(self) -> float:
        """Derivative order [-]."""
        return self._order

    @property
    def dt(self) -> float:
        """Sampling period [s]."""
        return self._dt

    @property
    def channels(self) -> int:
        """Number of channels (length of x and y)."""
        return self._channels

    @property
    def semantics(self) -> str:
        """'caputo' or 'rl'."""
        return self._semantics

    @property
    def n_samples(self) -> int:
        """Number of samples consumed since construction or the last :meth:`reset`."""
        return self._n

    @property
    @abc.abstractmethod
    def gain(self) -> float:
        """Weight of the newest sample x_n in y_n [s^-order]."""

    # --- stepping ----------------------------------------------------------------------------
    def step(self, x: Any) -> FloatArray:
        """Feed sample x_n (shape (channels,)) and return y_n = D^order x at t_n = n dt.

        Checks shape and finiteness, then calls :meth:`step_unchecked`.

        Args:
            x: the newest sample, shape (channels,).

        Returns:
            The derivative at the newest sample, a new array of shape (channels,).

        Raises:
            ShapeError: x does not have shape (channels,).
            NonFiniteError: x holds NaN or inf (the operator state is left untouched).
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape != self._shape:
            raise ShapeError("x", self._shape, x.shape, f"pass one sample per channel ({self._channels})")
        if not math.isfinite(x.dot(self._tiny)):
            raise NonFiniteError("x", x)
        return self.step_unchecked(x)

    @abc.abstractmethod
    def step_unchecked(self, x: FloatArray) -> FloatArray:
        """Like :meth:`step` without any check: x must be a float64 array of shape (channels,)."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget all samples: the next call is sample 0 again."""

    # --- state -------------------------------------------------------------------------------
    @abc.abstractmethod
    def _get_state(self) -> dict[str, Any]:
        """Return copies of the mutable state (arrays and scalars)."""

    @abc.abstractmethod
    def _set_state(self, state: dict[str, Any]) -> None:
        """Set the mutable state from a dictionary made by :meth:`_get_state`."""

    def _identity(self) -> dict[str, Any]:
        return {
            "scheme": self.scheme,
            "order": self._order,
            "dt": self._dt,
            "channels": self._channels,
            "semantics": self._semantics,
        }

    def snapshot(self) -> dict[str, Any]:
        """Return a copy of the complete state; :meth:`restore` brings the operator back to it."""
        state = self._identity()
        state["n"] = self._n
        state["data"] = self._get_state()
        return state

    def restore(self, state: dict[str, Any]) -> None:
        """Restore a state made by :meth:`snapshot` of an operator with the same configuration.

        Raises:
            ParameterError: the snapshot comes from an operator with another configuration.
        """
        if not isinstance(state, dict) or "data" not in state or "n" not in state:
            raise ParameterError(
                f"state of type {type(state).__name__} is not a snapshot; pass the dict returned by snapshot()"
            )
        mine = self._identity()
        theirs = {k: state.get(k) for k in mine}
        if theirs != mine:
            raise ParameterError(
                f"snapshot configuration {theirs} differs from this operator's {mine}; "
                "restore a snapshot into an operator built with the same arguments"
            )
        try:
            self._set_state(state["data"])
        except (KeyError, ValueError, TypeError) as exc:
            self.reset()
            raise ParameterError(
                f"snapshot data is incomplete or has wrong shapes ({exc}); the operator was reset. "
                "Pass a dict returned by snapshot() unchanged"
            ) from exc
        self._n = int(state["n"])

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(order={self._order!r}, dt={self._dt!r}, channels={self._channels}, "
            f"semantics={self._semantics!r})"
        )


def rl_correction(order: float, dt: float, n: int) -> float:
    """Weight of x(0) that turns a Caputo value at sample n >= 1 into Riemann-Liouville [s^-order].

    D_RL x(t_n) - D_C x(t_n) = x(0) t_n^-order / Gamma(1 - order).
    """
    return float((n * dt) ** -order / math.gamma(1.0 - order))

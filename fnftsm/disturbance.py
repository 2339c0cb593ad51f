"""External disturbances ``tau_d(t, q, v)`` acting on the plant (eq. 8) and measurement noise."""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._validation import finite_scalar, is_number, per_joint, positive_int
from fnftsm.errors import ParameterError

FloatArray = NDArray[np.float64]


class Disturbance(ABC):
    """Base class: a callable ``tau_d(t, q, v)`` [N m] of shape (nv,) with a JSON description.

    Subclasses that depend on time only set ``time_only = True``; the simulator then evaluates
    them once, vectorized (:meth:`evaluate_many`), before the loop.
    """

    time_only: bool = False

    @abstractmethod
    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """Disturbance torque at time t [s] and state (q, v)."""

    def evaluate_many(self, t: FloatArray) -> FloatArray:
        """Values at times t (N,) as (N, nv) for a time-only disturbance (subclasses vectorize it)."""
        if not self.time_only:
            raise ParameterError(
                f"{type(self).__name__} depends on the state (time_only = False): call it at (t, q, v)"
            )
        empty = np.zeros(0)
        return np.array([self(float(ti), empty, empty) for ti in np.asarray(t, dtype=float)])

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly description for metadata."""
        return {"type": type(self).__name__}


class NoDisturbance(Disturbance):
    """tau_d = 0."""

    time_only = True

    def __init__(self, nv: int) -> None:
        self._zero = np.zeros(positive_int("NoDisturbance nv", nv, "the number of joints"))

    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """Zero."""
        return self._zero

    def evaluate_many(self, t: FloatArray) -> FloatArray:
        """Zeros (N, nv)."""
        return np.zeros((np.size(t), self._zero.size))


class SinusoidalDisturbance(Disturbance):
    """``tau_d = amplitude sin(2 pi frequency t + phase)`` per joint.

    The paper's ``tau_d = 3 sin(2 pi t)`` is a scalar; fnftsm applies it to each joint
    (docs/theory.md, "The paper's ambiguities and the choices made"): ``SinusoidalDisturbance(nv, 3.0, 1.0)``.

    Args:
        nv: number of joints.
        amplitude: [N m], scalar or per joint.
        frequency: [Hz], scalar or per joint, >= 0.
        phase: [rad], scalar or per joint.
    """

    def __init__(self, nv: int, amplitude: ArrayLike = 3.0, frequency: ArrayLike = 1.0, phase: ArrayLike = 0.0):
        nv = positive_int("SinusoidalDisturbance nv", nv, "the number of joints")
        self.amplitude = per_joint("amplitude", amplitude, nv)
        self.frequency = per_joint("frequency", frequency, nv, nonnegative=True)
        self.phase = per_joint("phase", phase, nv)
        self._w = 2 * np.pi * self.frequency

    time_only = True

    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """A sin(2 pi f t + phase)."""
        return self.amplitude * np.sin(self._w * t + self.phase)

    def evaluate_many(self, t: FloatArray) -> FloatArray:
        """A sin(2 pi f t + phase) at times t, (N, nv)."""
        return self.amplitude * np.sin(np.multiply.outer(t, self._w) + self.phase)

    def to_dict(self) -> dict[str, Any]:
        """Description."""
        return {
            "type": "sinusoidal",
            "amplitude_Nm": self.amplitude.tolist(),
            "frequency_hz": self.frequency.tolist(),
            "phase_rad": self.phase.tolist(),
        }


class ConstantDisturbance(Disturbance):
    """A constant torque [N m] per joint, optionally starting at ``t_on`` [s] (a step)."""

    def __init__(self, nv: int, value: ArrayLike, t_on: float = 0.0) -> None:
        nv = positive_int("ConstantDisturbance nv", nv, "the number of joints")
        self.value = per_joint("value", value, nv)
        self.t_on = finite_scalar("ConstantDisturbance t_on", t_on, "[s]")
        self._zero = np.zeros(nv)

    time_only = True

    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """Value after t_on, zero before."""
        return self.value if t >= self.t_on else self._zero

    def evaluate_many(self, t: FloatArray) -> FloatArray:
        """Values at times t, (N, nv)."""
        return np.where((np.asarray(t) >= self.t_on)[:, None], self.value, 0.0)

    def to_dict(self) -> dict[str, Any]:
        """Description."""
        return {"type": "constant", "value_Nm": self.value.tolist(), "t_on_s": self.t_on}


class FunctionDisturbance(Disturbance):
    """Wrap a user function ``f(t, q, v) -> (nv,)``; with ``nv`` given, a scalar result acts on every joint.

    The paper's ``tau_d = 3 sin(2 pi t)`` is a scalar: ``FunctionDisturbance(lambda t, q, v: 3 * np.sin(2 * np.pi * t),
    nv=2)`` applies it to each joint.
    """

    def __init__(self, func: Any, description: str = "", nv: int | None = None) -> None:
        if not callable(func):
            raise ParameterError(f"disturbance {func!r} must be callable as f(t, q, v) -> tau_d of shape (nv,)")
        check_signature(func)
        if nv is not None:
            nv = positive_int("FunctionDisturbance nv", nv, "the number of joints")
        self.func = func
        self.description = description or getattr(func, "__name__", "function")
        self.nv = nv

    def __call__(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """Call the function (scalar results broadcast to every joint when nv is known)."""
        out = np.asarray(self.func(t, q, v), dtype=float)
        if self.nv is not None and out.ndim == 0:
            return np.full(self.nv, float(out))
        return out

    def to_dict(self) -> dict[str, Any]:
        """Description."""
        return {"type": "function", "description": self.description}


def check_signature(func: Any) -> None:
    """Refuse a callable that cannot be called as ``func(t, q, v)`` (where Python can tell from its signature).

    Raises:
        ParameterError: naming the function, its signature and the call fnftsm makes.
    """
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # builtins and some C callables have no signature: the call decides
        return
    try:
        sig.bind(0.0, None, None)
    except TypeError as exc:
        name = getattr(func, "__qualname__", type(func).__name__)
        raise ParameterError(
            f"disturbance {name}{sig} cannot be called as f(t, q, v) ({exc}); fnftsm calls it with the time [s], "
            "the configuration q and the velocity v: define it as def f(t, q, v) (use lambda t, q, v: ... for "
            "a function of time only)"
        ) from None


@dataclass(frozen=True)
class MeasurementNoise:
    """Seeded white Gaussian noise on the measured q and v (sampled-data mode).

    Args:
        q_std: standard deviation on each joint coordinate [rad or m].
        v_std: standard deviation on each velocity [rad/s or m/s].
        seed: seed of ``numpy.random.default_rng``.
    """

    q_std: float = 0.0
    v_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("q_std", "v_std"):
            val = getattr(self, name)
            if not is_number(val):
                raise ParameterError(f"MeasurementNoise.{name} = {val!r} must be a number >= 0")
            if not np.isfinite(val) or val < 0:
                raise ParameterError(f"MeasurementNoise.{name} = {val!r} must be >= 0")
        check_seed("MeasurementNoise.seed", self.seed)

    def to_dict(self) -> dict[str, Any]:
        """Description."""
        return asdict(self)


def check_seed(name: str, seed: object) -> int:
    """Return ``seed`` as an int after checking that it is a non-negative integer (``numpy.random`` seeds).

    Raises:
        ParameterError: naming the value and the rule.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        if isinstance(seed, (float, np.floating)) and float(seed).is_integer() and seed >= 0:
            return int(seed)
        raise ParameterError(f"{name} = {seed!r} must be a non-negative integer (a numpy.random seed), e.g. 0")
    if seed < 0:
        raise ParameterError(f"{name} = {seed!r} must be a non-negative integer (a numpy.random seed), e.g. 0")
    return int(seed)

"""Exceptions and warnings of fnftsm.

Every exception the library raises on purpose derives from :class:`FnftsmError`;
each leaf also subclasses the matching built-in, so ``except ValueError`` keeps
working for callers that do not know fnftsm. Messages give the value, the rule and
the fix.
"""

from __future__ import annotations

from typing import Any


class FnftsmError(Exception):
    """Root of every exception raised by fnftsm."""


class ParameterError(FnftsmError, ValueError):
    """A parameter violates a rule (range, sign, type, consistency)."""


class ShapeError(FnftsmError, ValueError):
    """An array has the wrong shape.

    Attributes:
        name: name of the argument.
        expected: the expected shape.
        received: the received shape.
    """

    def __init__(self, name: str, expected: tuple[int, ...], received: tuple[int, ...], hint: str = "") -> None:
        self.name = name
        self.expected = tuple(expected)
        self.received = tuple(received)
        msg = f"{name} must have shape {self.expected}, got shape {self.received}"
        if hint:
            msg += f"; {hint}"
        super().__init__(msg)


class NonFiniteError(FnftsmError, ValueError):
    """An input holds NaN or inf where it would silently propagate."""

    def __init__(self, name: str, value: Any) -> None:
        self.name = name
        self.value = value
        super().__init__(
            f"{name} contains NaN or inf ({value!r}); pass finite values "
            "(check the state or reference that produced it)"
        )


class RobotNotFoundError(FnftsmError, KeyError):
    """A robot name is neither built in, nor in example-robot-data, nor a file."""

    def __init__(self, name: str, valid: list[str]) -> None:
        self.name = name
        self.valid = list(valid)
        super().__init__(name)

    def __str__(self) -> str:
        return (
            f"unknown robot {self.name!r}: not a built-in robot, not an example-robot-data name, "
            f"and not an existing URDF file. Valid names: {', '.join(self.valid)}"
        )


class URDFError(FnftsmError, ValueError):
    """A URDF file is missing or cannot be parsed."""

    def __init__(self, path: str, complaint: str) -> None:
        self.path = path
        self.complaint = complaint
        super().__init__(f"cannot load URDF {path!r}: {complaint}")


class UnsupportedModelError(FnftsmError, ValueError):
    """A model has a structure fnftsm does not support (floating base, joint type, no actuated joint)."""


class StabilityError(FnftsmError, ValueError):
    """A controller configuration cannot be stable at its control period."""


class SimulationDiverged(FnftsmError, RuntimeError):
    """A simulation left its admissible region; the part computed so far is kept.

    Attributes:
        time: simulated time at which the check tripped [s].
        check: which check tripped.
        q: configuration at that time.
        v: velocity at that time.
        result: the partial :class:`fnftsm.Result` up to that time, or None.
    """

    def __init__(self, time: float, check: str, q: Any, v: Any, result: Any = None) -> None:
        self.time = float(time)
        self.check = check
        self.q = q
        self.v = v
        self.result = result
        super().__init__(
            f"simulation diverged at t = {self.time:.6g} s: {check}; q = {q!r}, v = {v!r}. "
            "The partial result up to this time is in the exception's .result attribute. "
            "Lower the gains, use a band-limited fractional operator or a faster control rate."
        )


class SimulationInterrupted(FnftsmError, KeyboardInterrupt):
    """A simulation was stopped by SIGINT or SIGTERM; the part computed so far is kept.

    Derives from ``KeyboardInterrupt`` so that ``except Exception`` does not swallow it.

    Attributes:
        time: simulated time of the last completed sample [s].
        signal_name: ``"SIGINT"`` or ``"SIGTERM"`` (or ``"KeyboardInterrupt"`` when unknown).
        result: the partial :class:`fnftsm.Result` (``metadata["status"] == "interrupted"``), or None.
    """

    def __init__(self, time: float, signal_name: str = "KeyboardInterrupt", result: Any = None) -> None:
        self.time = float(time)
        self.signal_name = signal_name
        self.result = result
        super().__init__(
            f"simulation interrupted ({signal_name}) at t = {self.time:.6g} s; the partial result up to this "
            "time is in the exception's .result attribute"
        )


class OutputError(FnftsmError, OSError):
    """An output file or directory cannot be written.

    Attributes:
        path: the file or directory.
        reason: what is wrong with it.
    """

    def __init__(self, path: Any, reason: str, fix: str) -> None:
        self.path = str(path)
        self.reason = reason
        self.fix = fix
        super().__init__(f"output {self.path!r} {reason}; {fix}")

    def __str__(self) -> str:
        return f"output {self.path!r} {self.reason}; {self.fix}"


class StudyStorageError(FnftsmError, OSError):
    """A tuning study's storage (an SQLite file or an SQLAlchemy URL) cannot be opened."""


class StudyMismatchError(FnftsmError, ValueError):
    """A stored tuning study was created with another robot, method, scenario, space or objective."""


class MissingDependencyError(FnftsmError, ImportError):
    """An optional dependency is not installed; the message names the extra that brings it.

    Attributes:
        package: the missing import name.
        extra: the fnftsm extra to install (``pip install "fnftsm[extra]"``).
        feature: what needs it.
    """

    def __init__(self, package: str, extra: str, feature: str) -> None:
        self.package = package
        self.extra = extra
        self.feature = feature
        super().__init__(
            f"{feature} needs {package}, which is not installed; install it with "
            f'pip install "fnftsm[{extra}]" (or pip install {package})',
            name=package,
        )


def require(module: str, extra: str, feature: str, package: str | None = None) -> Any:
    """Import ``module`` or raise :class:`MissingDependencyError` naming ``extra``."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(package or module.split(".")[0], extra, feature) from exc


class FnftsmWarning(UserWarning):
    """Base class of fnftsm's warnings."""


class HorizonWarning(FnftsmWarning):
    """A constant-memory fractional operator ran past its design horizon."""


class StabilityOverrideWarning(FnftsmWarning):
    """A configuration that fails the stability check runs because the user overrode it."""


class FnftsmDeprecationWarning(FnftsmWarning, DeprecationWarning):
    """A deprecated fnftsm feature is used."""

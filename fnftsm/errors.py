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
        import difflib

        near = difflib.get_close_matches(str(self.name), self.valid, n=3)
        hint = f"Did you mean {' or '.join(map(repr, near))}? " if near else ""
        return (
            f"unknown robot {self.name!r}: not a built-in robot, not an example-robot-data name, "
            f"and not an existing URDF file. {hint}Valid names: {', '.join(self.valid)}"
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

    The message ends with advice that looks at the cause, read from the partial result by
    :func:`fnftsm.simulation.diagnosis.divergence_advice` (a failure at the first step points at
    the input or the model, an error that flips sign every control period while growing at the
    control period, a smooth growth at the gains or the plant/model mismatch).

    Attributes:
        time: simulated time at which the check tripped [s].
        check: which check tripped.
        q: configuration at that time.
        v: velocity at that time.
        result: the partial :class:`fnftsm.Result` up to that time, or None.
        cause: ``"input"``, ``"model"``, ``"step"``, ``"gains"`` or ``"unknown"``.
        advice: what to change.
    """

    #: The advice when nothing is known of the run.
    UNKNOWN_ADVICE = "lower the gains, use a band-limited fractional operator or a faster control rate"

    def __init__(
        self,
        time: float,
        check: str,
        q: Any,
        v: Any,
        result: Any = None,
        cause: str = "unknown",
        advice: str = UNKNOWN_ADVICE,
    ) -> None:
        self.time = float(time)
        self.check = check
        self.q = q
        self.v = v
        self.result = result
        self.cause, self.advice = cause, advice
        super().__init__(
            f"simulation diverged at t = {self.time:.6g} s: {check}; q = {q!r}, v = {v!r}. "
            "The partial result up to this time is in the exception's .result attribute. "
            f"Likely cause ({self.cause}): {self.advice}"
        )


class SimulationInterrupted(FnftsmError, KeyboardInterrupt):
    """A simulation was stopped by SIGINT or SIGTERM; the part computed so far is kept.

    Both a ``KeyboardInterrupt`` (so ``except KeyboardInterrupt``, the CLI's exit 130/143 and the executors'
    stop treat it as the interrupt it is) and an :class:`FnftsmError`. ``FnftsmError`` derives from
    ``Exception``, so ``except Exception`` and ``except FnftsmError`` catch it too: code that must let an
    interrupt through catches ``KeyboardInterrupt`` first and re-raises it, as fnftsm's executors and CLI do.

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


class Terminated(KeyboardInterrupt):
    """SIGTERM turned into an exception (by the CLI, for a command's duration) so that cleanups run.

    A ``KeyboardInterrupt`` like SIGINT's, not an :class:`FnftsmError`: ``except Exception`` lets it pass.
    """

    signal_name = "SIGTERM"


class FileError(FnftsmError):
    """A file or directory fnftsm cannot use: the path, what is wrong with it, and the fix.

    The message is ``template`` filled with the fields, built once.

    Attributes:
        path: the file or directory.
        reason: what is wrong with it.
        fix: how to get a valid one.
    """

    template = "{path!r} {reason}; {fix}"

    def __init__(self, path: Any, reason: str, fix: str) -> None:
        self.path = str(path)
        self.reason = reason
        self.fix = fix
        super().__init__(self.template.format(path=self.path, reason=reason, fix=fix))

    def __reduce__(self) -> tuple[Any, ...]:  # pickled with its fields (e.g. back from a worker process)
        return type(self), (self.path, self.reason, self.fix)


class OutputError(FileError, OSError):
    """An output file or directory cannot be written."""

    template = "output {path!r} {reason}; {fix}"


class InputFileError(FileError, OSError):
    """A file given as input is not a regular file, or is larger than fnftsm reads."""

    template = "input {path!r} {reason}; {fix}"


class StudyStorageError(FnftsmError, OSError):
    """A tuning study's storage (an SQLite file or an SQLAlchemy URL) cannot be opened."""


class WorkerLostError(FnftsmError, RuntimeError):
    """Cases that a study needs were lost with their worker (a killed process) twice; rerunning resumes."""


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


class ReportInputError(FileError, ValueError):
    """An input of the HTML report holds nothing fnftsm wrote, or a file of it is unreadable."""


def require(module: str, extra: str, feature: str, package: str | None = None) -> Any:
    """Import ``module`` or raise :class:`MissingDependencyError` naming ``extra``."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(package or module.split(".")[0], extra, feature) from exc


class ResultFileError(FileError, ValueError):
    """A file is not a readable saved :class:`fnftsm.Result` (truncated, corrupt, foreign or oversized)."""

    template = "{path!r} is not a readable saved Result: {reason}; {fix}"

    def __init__(self, path: Any, reason: str, fix: str = "load files written by Result.save") -> None:
        super().__init__(path, reason, fix)


class StudyFileError(FileError, ValueError):
    """A study file (``StudyResult.to_json`` output or a study journal) is missing, malformed or incomplete."""

    template = "study file {path!r} {reason}; {fix}"

    def __init__(self, path: Any, reason: str, fix: str = "pass a file written by StudyResult.to_json") -> None:
        super().__init__(path, reason, fix)


class ResourceLimitError(FnftsmError, MemoryError):
    """A run or study would need more memory (or work) than the limit allows; refused before it starts.

    Attributes:
        needed: the estimate [bytes].
        limit: the limit in force [bytes].
        what: what the estimate is for.
        fix: what to change.
    """

    def __init__(self, what: str, needed: float, limit: float, fix: str) -> None:
        self.what = what
        self.needed = float(needed)
        self.limit = float(limit)
        self.fix = fix
        super().__init__(
            f"{what} would need about {_bytes(self.needed)} of memory, over the limit of {_bytes(self.limit)} "
            f"(half the available memory unless FNFTSM_MEMORY_LIMIT says otherwise); nothing was run. {fix}"
        )


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


class ViewerConnectionError(FnftsmError, ConnectionError):
    """No Meshcat server answered at an address within the timeout."""


class DaskConnectionError(FnftsmError, ConnectionError):
    """A Dask client cannot reach its scheduler (dead address, closed cluster or client)."""


class CaseFailedError(FnftsmError, RuntimeError):
    """A case raised an exception other than :class:`SimulationDiverged` in its worker.

    Attributes:
        index: position of the case in the batch.
        case: the case that raised (a :class:`fnftsm.studies.Case`).
        error_type: name of the exception's class.
        error_message: the exception's message.
        worker_traceback: the traceback as formatted in the worker.
        records: the records completed before the failure was seen (in batch order).
    """

    def __init__(
        self,
        index: int,
        case: Any,
        error_type: str,
        error_message: str,
        worker_traceback: str = "",
        records: list[dict[str, Any]] | None = None,
    ) -> None:
        self.index = index
        self.case = case
        self.error_type = error_type
        self.error_message = error_message
        self.worker_traceback = worker_traceback
        self.records = list(records or [])
        super().__init__(
            f"case {index} ({case.label or case.controller}) raised {error_type}: {error_message}. "
            f"The case: {case.to_dict()}. Re-run it alone with fnftsm.studies.run_case(err.case) to debug, "
            "or pass on_error='record' to keep going. Worker traceback:\n" + worker_traceback
        )


class FnftsmWarning(UserWarning):
    """Base class of fnftsm's warnings."""


class HorizonWarning(FnftsmWarning):
    """A constant-memory fractional operator ran past its design horizon."""


class StabilityOverrideWarning(FnftsmWarning):
    """A configuration that fails the stability check runs because the user overrode it."""


class ReportSizeWarning(FnftsmWarning):
    """An HTML report would pass its size limit with a replay embedded; the replay is linked instead."""


class FnftsmDeprecationWarning(FnftsmWarning, DeprecationWarning):
    """A deprecated fnftsm feature is used."""


class PhysicalModelError(FnftsmError, ValueError):
    """A robot model is physically invalid: it cannot be simulated, whatever the controller or the step.

    Raised at load (and when a perturbed plant is built) for a negative or non-finite mass, a rotational
    inertia that is not positive semi-definite or breaks the triangle inequalities, a zero joint axis,
    non-finite gravity or lock values, negative friction or armature, or a mass matrix that is singular
    at the neutral configuration.

    Attributes:
        source: the robot (name or path).
        problem: what is wrong, with the value.
        fix: how to fix it.
    """

    def __init__(self, source: str, problem: str, fix: str) -> None:
        self.source = source
        self.problem = problem
        self.fix = fix
        super().__init__(f"{source}: {problem}; {fix}")


class MimicJointError(UnsupportedModelError):
    """A URDF ``<mimic>`` joint is left free: fnftsm cannot follow it, so it must be locked.

    Attributes:
        source: the robot (name or path).
        mimics: {follower joint: leader joint} of the mimic joints left unlocked.
    """

    def __init__(self, source: str, mimics: dict[str, str]) -> None:
        self.source = source
        self.mimics = dict(mimics)
        pairs = ", ".join(f"{f!r} mimics {lead!r}" for f, lead in self.mimics.items())
        names = sorted({*self.mimics, *self.mimics.values()})
        super().__init__(
            f"{source}: {pairs} (URDF <mimic>); Pinocchio's forward dynamics (ABA) cannot enforce mimic "
            "constraints, and simulating them as independent joints would be silently wrong. Lock them: "
            f"lock={names!r} (CLI: --lock {' '.join(names)})"
        )


class ModelTooLargeError(FnftsmError, MemoryError):
    """A model is too large for Pinocchio to allocate its data.

    Attributes:
        source: the robot (name or path).
        nv: its number of velocity degrees of freedom.
    """

    def __init__(self, source: str, nv: int, njoints: int) -> None:
        self.source = source
        self.nv = int(nv)
        super().__init__(
            f"{source}: Pinocchio could not allocate the dynamics data of a model with {njoints} joints "
            f"(nv = {nv}): out of memory. Lock the joints you do not control (lock=[...], glob patterns "
            "such as 'finger_*' allowed) or split the URDF"
        )


class ReferenceLimitWarning(FnftsmWarning):
    """A reference leaves the robot's position limits (the plant is not stopped by them: the run is unphysical)."""


class MetricWindowWarning(FnftsmWarning):
    """A metric's window after ``t0`` holds too few samples to be the average it is named for."""


class TimeGridWarning(FnftsmWarning):
    """A time grid (control period, logging period) does something the caller may not expect."""


class UnreachablePathError(FnftsmError, ValueError):
    """A tool path the joint reference cannot follow: refused before the run.

    Raised by the task-space IK (:mod:`fnftsm.task.ik`) when the path leaves the workspace or needs
    more than the joint position or velocity limits allow.

    Attributes:
        time: the first time the IK misses the path [s].
        position: the target position there [m], (x, y, z).
        orientation: the target orientation there, quaternion (x, y, z, w), when tracked, else None.
        distance_mm: the position missed [mm].
        angle_deg: the orientation missed [deg] (0 when orientation is not tracked).
        reason: what stops the IK (a joint at a limit, or the workspace's edge).
    """

    def __init__(
        self,
        time: float,
        position: Any,
        distance_mm: float,
        angle_deg: float,
        reason: str,
        fix: str,
        orientation: Any = None,
    ) -> None:
        self.time = float(time)
        self.position = [float(x) for x in position]
        self.orientation = None if orientation is None else [float(x) for x in orientation]
        self.distance_mm = float(distance_mm)
        self.angle_deg = float(angle_deg)
        self.reason = reason
        xyz = ", ".join(f"{x:.4g}" for x in self.position)
        pose = f"({xyz}) m"
        if self.orientation is not None:
            pose += ", quaternion (" + ", ".join(f"{x:.4g}" for x in self.orientation) + ")"
        super().__init__(
            f"the tool path is unreachable at t = {self.time:.4g} s: the target {pose} is missed by "
            f"{self.distance_mm:.3g} mm and {self.angle_deg:.3g} deg ({reason}); nothing was run. {fix}"
        )

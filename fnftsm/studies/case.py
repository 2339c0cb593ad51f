"""A declarative, picklable description of one closed-loop run.

A :class:`Case` holds only names, numbers and small frozen dataclasses (``RandomPerturbation``,
``Payload``, ``MeasurementNoise``): what crosses a process or network boundary is this
description, never a robot. :func:`fnftsm.studies.worker.run_case` rebuilds everything from it.
"""

from __future__ import annotations

import inspect
import math
import numbers
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from fnftsm._io import jsonable
from fnftsm.control.controller import Controller
from fnftsm.control.registry import get_controller, load_params, resolve_name
from fnftsm.disturbance import ConstantDisturbance, Disturbance, MeasurementNoise, SinusoidalDisturbance
from fnftsm.dynamics import Payload, RandomPerturbation, perturb
from fnftsm.errors import ParameterError
from fnftsm.reference import ConstantReference, PaperReference, QuinticReference, Reference, SinusoidReference
from fnftsm.simulation import simulate

__all__ = ["DISTURBANCES", "REFERENCES", "Case", "controller_parameters"]

#: Reference ``type`` -> class; the other keys of the description are its constructor's arguments
#: (the layout of ``Reference.to_dict()``).
REFERENCES: dict[str, type[Reference]] = {
    "PaperReference": PaperReference,
    "SinusoidReference": SinusoidReference,
    "QuinticReference": QuinticReference,
    "ConstantReference": ConstantReference,
}

#: Disturbance ``type`` -> class; the other keys are its constructor's arguments except ``nv``.
DISTURBANCES: dict[str, Callable[..., Disturbance]] = {
    "sinusoidal": SinusoidalDisturbance,
    "constant": ConstantDisturbance,
}

# simulate() arguments a Case sets through its own fields; the rest may go in Case.options.
_OWN_SIMULATE_ARGS = {"plant", "controller", "reference", "duration", "q0", "v0", "mode", "dt", "disturbance"}
_OWN_SIMULATE_ARGS |= {"torque_limit", "noise", "progress", "metadata"}
_SIMULATE_OPTIONS = sorted(set(inspect.signature(simulate).parameters) - _OWN_SIMULATE_ARGS)
_PERTURB_ARGS = sorted(set(inspect.signature(perturb).parameters) - {"robot"})


def _description(name: str, value: Any, registry: Mapping[str, Any]) -> dict[str, Any]:
    if isinstance(value, Reference):
        value = value.to_dict()
    if not isinstance(value, Mapping) or "type" not in value:
        raise ParameterError(
            f"{name} = {value!r} must be a mapping with a 'type' key, e.g. {{'type': {next(iter(registry))!r}}}"
        )
    if value["type"] not in registry:
        raise ParameterError(f"{name} type {value['type']!r} is unknown; valid types: {', '.join(registry)}")
    return dict(value)


def controller_parameters(controller: str, scheme: str = "oustaloup") -> list[str]:
    """Names of the parameters a controller factory accepts (besides ``robot`` and ``dt``).

    Args:
        controller: a controller name or alias of :mod:`fnftsm.control.registry`.
        scheme: the fractional scheme in effect; methods 1 and 3 also accept its options.

    Returns:
        The sorted names.

    Raises:
        ParameterError: the controller name is unknown (the valid ones are listed).
    """
    return get_controller(controller).parameters(scheme)


def _positive_finite(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, numbers.Real) and math.isfinite(x) and float(x) > 0


@dataclass(frozen=True)
class Case:
    """One closed-loop run, described by names and numbers only (picklable, JSON round trip).

    Args:
        controller: controller name or alias (:mod:`fnftsm.control.registry`); stored as the canonical name.
        params: keyword arguments of the controller factory (gains, scheme, ...), or the path of a JSON
            file holding them (a ``best.json`` of ``python -m fnftsm tune`` or a plain object).
        robot: robot name or URDF path, as for :func:`fnftsm.load_robot`.
        lock: joints to lock (a list of names or a mapping name -> coordinate [rad or m]), or None.
        gravity: gravity for :func:`fnftsm.load_robot` [m/s^2], or None (the model's).
        reference: ``{"type": <REFERENCES key>, **constructor arguments}`` (``Reference.to_dict()``'s
            layout), or a :class:`~fnftsm.reference.Reference`, which is stored as its description.
        disturbance: ``{"type": "sinusoidal" | "constant", **constructor arguments but nv}`` or None;
            amplitudes [N m], frequencies [Hz].
        perturbation: keyword arguments of :func:`fnftsm.dynamics.perturb` that make the plant from
            the nominal model, e.g. ``{"random": RandomPerturbation(0.1, 0.1, 0.01, seed=3)}``;
            empty: the plant is an exact copy of the nominal model.
        duration: simulated time [s].
        dt: control period [s] in sampled mode; must be None in continuous mode.
        mode: ``"sampled"`` or ``"continuous"``.
        q0: initial configuration, or None (the reference at t = 0).
        v0: initial velocity [rad/s], or None (zero).
        torque_limit: None, ``"urdf"`` or limits [N m] (scalar or per joint).
        noise: seeded measurement noise (sampled mode), or None.
        options: further keyword arguments of :func:`fnftsm.simulation.simulate` (``substeps``,
            ``delay``, ``max_speed``, ``log_dt``, ``method``, ``rtol``, ``atol``, ``t0``).
        metric_tol: error band of the band times in the metrics [rad].
        metric_t0: start of the steady-state window of the metrics [s], 0 <= metric_t0 <= duration.
        label: free text carried into the record.
        path: a tool path (:func:`fnftsm.task.spec.parse_path`: a specification such as
            ``"circle:radius=0.1,period=4,plane=xy"``, a file name, a description or a Path), stored as its
            description; the reference is then its IK on the nominal model (``reference`` is ignored) and
            the record's metrics gain the task metrics (tool error in mm).
        frame: the tool frame of ``path`` (default: the robot's last frame).
        ik: keyword arguments of :class:`fnftsm.task.IKOptions` (e.g. ``{"dt": 5e-4}``).

    A Case is frozen; its dict fields are copied at construction (it is not hashable). Derive
    variants with :func:`dataclasses.replace` or :meth:`with_params`.
    """

    controller: str = "method1"
    params: dict[str, Any] = field(default_factory=dict)
    robot: str = "two_link"
    lock: list[str] | dict[str, float] | None = None
    gravity: float | list[float] | None = None
    reference: dict[str, Any] = field(default_factory=lambda: {"type": "PaperReference"})
    disturbance: dict[str, Any] | None = None
    perturbation: dict[str, Any] = field(default_factory=dict)
    duration: float = 10.0
    dt: float | None = 1e-3
    mode: str = "sampled"
    q0: list[float] | None = None
    v0: list[float] | None = None
    torque_limit: Any = None
    noise: MeasurementNoise | None = None
    options: dict[str, Any] = field(default_factory=dict)
    metric_tol: float = 0.01
    metric_t0: float = 2.0
    label: str = ""
    path: dict[str, Any] | None = None
    frame: str | None = None
    ik: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("controller", resolve_name(self.controller))
        if isinstance(self.params, str | os.PathLike):
            put("params", load_params(self.params, self.controller, self.robot))
        if not isinstance(self.params, Mapping):
            raise ParameterError(f"params = {self.params!r} must be a mapping of controller keyword arguments")
        # Tuples and numpy values become lists, so that a JSON round trip gives an equal case.
        put("params", {str(k): jsonable(v) for k, v in self.params.items()})
        if isinstance(self.lock, str):
            raise ParameterError(f"lock = {self.lock!r} must be a list of joint names or a mapping, not a string")
        if self.lock is not None:
            put("lock", dict(self.lock) if isinstance(self.lock, Mapping) else list(self.lock))
        put("reference", _description("reference", self.reference, REFERENCES))
        if self.disturbance is not None:
            put("disturbance", _description("disturbance", self.disturbance, DISTURBANCES))
        put("perturbation", self._checked_perturbation(self.perturbation))
        if self.mode not in {"sampled", "continuous"}:
            raise ParameterError(f"mode = {self.mode!r} must be 'sampled' or 'continuous'")
        if self.mode == "sampled" and self.dt is None:
            raise ParameterError("mode='sampled' needs a control period: pass dt (e.g. dt=1e-3 s)")
        if self.mode == "continuous" and self.dt is not None:
            raise ParameterError(
                f"mode='continuous' builds the continuous-time controller: pass dt=None (got dt={self.dt!r} s)"
            )
        for name in ("duration", "dt", "metric_tol"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} = {value!r} must be a positive finite number")
        if not 0.0 <= self.metric_t0 <= self.duration:
            raise ParameterError(
                f"metric_t0 = {self.metric_t0!r} s must lie in [0, duration = {self.duration!r} s]; "
                "pass a smaller metric_t0 for short runs"
            )
        for name in ("q0", "v0"):
            value = getattr(self, name)
            if value is not None:
                put(name, [float(x) for x in value])
        if isinstance(self.noise, Mapping):
            put("noise", MeasurementNoise(**self.noise))
        if self.noise is not None and not isinstance(self.noise, MeasurementNoise):
            raise ParameterError(f"noise = {self.noise!r} must be a fnftsm.disturbance.MeasurementNoise or None")
        if self.noise is not None and self.mode != "sampled":
            raise ParameterError("noise is a sampled-data effect; use mode='sampled' or noise=None")
        unknown = sorted(set(self.options) - set(_SIMULATE_OPTIONS))
        if unknown:
            raise ParameterError(
                f"unknown simulate option(s) {', '.join(unknown)}; valid options: {', '.join(_SIMULATE_OPTIONS)} "
                "(the others are fields of Case)"
            )
        put("options", dict(self.options))
        if isinstance(self.torque_limit, list | tuple) or hasattr(self.torque_limit, "tolist"):
            put("torque_limit", jsonable(self.torque_limit))
        if self.torque_limit is not None and not isinstance(self.torque_limit, str):
            values = self.torque_limit if isinstance(self.torque_limit, list | tuple) else [self.torque_limit]
            if not all(_positive_finite(x) for x in values):
                raise ParameterError(
                    f"torque_limit = {self.torque_limit!r}: a study's limits are positive finite numbers [N m] "
                    "(stored in its JSON); give 'urdf', finite limits or None"
                )
        if self.gravity is not None and not isinstance(self.gravity, int | float):
            put("gravity", [float(x) for x in self.gravity])
        if self.path is not None:
            from fnftsm.task.spec import path_description

            put("path", jsonable(path_description(self.path)))
        if self.frame is not None and not (isinstance(self.frame, str) and self.frame):
            raise ParameterError(f"frame = {self.frame!r} must be a frame name (a non-empty string) or None")
        if not isinstance(self.ik, Mapping):
            raise ParameterError(f"ik = {self.ik!r} must be a mapping of fnftsm.task.IKOptions arguments")
        if self.ik:
            from fnftsm.task import IKOptions

            try:
                IKOptions(**self.ik)
            except TypeError:
                valid = ", ".join(f.name for f in fields(IKOptions))
                raise ParameterError(f"ik = {dict(self.ik)!r} has unknown option(s); valid: {valid}") from None
        put("ik", dict(self.ik))

    @staticmethod
    def _checked_perturbation(value: Mapping[str, Any]) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise ParameterError(f"perturbation = {value!r} must be a mapping of fnftsm.dynamics.perturb arguments")
        unknown = sorted(set(value) - set(_PERTURB_ARGS))
        if unknown:
            raise ParameterError(
                f"unknown perturbation argument(s) {', '.join(unknown)}; valid: {', '.join(_PERTURB_ARGS)}"
            )
        out = dict(value)
        if isinstance(out.get("random"), Mapping):
            out["random"] = RandomPerturbation(**out["random"])
        payload = out.get("payload")
        if payload is not None:
            items = [payload] if isinstance(payload, Payload | Mapping) else list(payload)
            out["payload"] = [
                Payload(p["frame"], p["mass"], tuple(p.get("offset", (0.0, 0.0, 0.0)))) if isinstance(p, Mapping) else p
                for p in items
            ]
        return out

    def simulate(self, plant: Any, controller: Controller, reference: Reference, disturbance: Any, **extra: Any) -> Any:
        """Run :func:`fnftsm.simulation.simulate` with this case's settings.

        Duration, initial state, mode, torque limit, noise and ``options`` come from the case; ``extra``
        (e.g. ``progress``, ``metadata``) is added. The parts are the ones :func:`build_case` made from it.
        """
        return simulate(
            plant,
            controller,
            reference,
            duration=self.duration,
            q0=self.q0,
            v0=self.v0,
            mode=self.mode,
            disturbance=disturbance,
            torque_limit=self.torque_limit,
            noise=self.noise,
            **{**self.options, **extra},
        )

    def make_reference(self, nv: int) -> Reference:
        """The reference this case describes, for a robot of ``nv`` joints.

        Raises:
            ParameterError: the reference does not have ``nv`` coordinates.
        """
        reference = REFERENCES[self.reference["type"]](**{k: v for k, v in self.reference.items() if k != "type"})
        if reference.nv != nv:
            raise ParameterError(
                f"reference {self.reference} has nv={reference.nv} but robot {self.robot!r} has nv={nv}; "
                "give one reference coordinate per joint"
            )
        return reference

    def make_task_reference(self, robot: Any) -> Reference:
        """The joint reference of this case's tool path on ``robot`` (the nominal model), by IK (cached).

        Raises:
            ParameterError: the case has no path, or an unknown frame.
            UnreachablePathError: the path cannot be followed within the joint limits.
        """
        if self.path is None:
            raise ParameterError("this case has no tool path; set path=... (e.g. 'circle:radius=0.1,period=4')")
        from fnftsm.task import IKOptions, path_from_dict, solve_path

        home = None if self.q0 is None else robot.coordinates(self.q0)
        return solve_path(
            robot,
            path_from_dict(self.path),
            duration=self.duration,
            frame=self.frame,
            options=IKOptions(**self.ik),
            home=home,
            control_dt=self.dt,
        )

    def make_disturbance(self, nv: int) -> Disturbance | None:
        """The disturbance this case describes on ``nv`` joints, or None."""
        if self.disturbance is None:
            return None
        return DISTURBANCES[self.disturbance["type"]](nv, **{k: v for k, v in self.disturbance.items() if k != "type"})

    def with_params(self, **params: Any) -> Case:
        """A copy with these controller parameters added or replaced."""
        return replace(self, params={**self.params, **params})

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly description; :meth:`from_dict` inverts it."""
        return {f.name: jsonable(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Case:
        """Rebuild a Case from :meth:`to_dict`'s output (e.g. read from a study's JSON file).

        Raises:
            ParameterError: a key is not a field of Case.
        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ParameterError(
                f"unknown Case field(s) {', '.join(unknown)}; valid fields: {', '.join(sorted(names))}"
            )
        return cls(**dict(data))

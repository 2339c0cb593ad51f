"""One registry of controller names: factory, aliases, tunable parameter space, default gains.

Every part of fnftsm that takes a controller by name (the CLI's ``--method``, :class:`fnftsm.studies.Case`,
:mod:`fnftsm.paper`, ``python -m fnftsm tune``) resolves it here::

    from fnftsm.control.registry import get_controller
    spec = get_controller("ctc")            # an alias of "ctc_pd"
    ctrl = spec.build(robot, 1e-3, kp=900.0)
    space = spec.space.narrowed(kp=(100.0, 2000.0)).extended(Param("ki", 1.0, 100.0, log=True))

Each entry declares the parameters a tuner may vary: a range (linear or logarithmic, real or
integer) or a categorical choice, e.g. the odd pair ``p/q`` of eq. (12) as one of the pairs with
``1 < q/p < 2``. Every sampled gain is the same on all joints (a scalar), which keeps the space's
size independent of the robot.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from numpy.typing import ArrayLike

from fnftsm.control.baselines import ComputedTorque, boundary_layer_smc
from fnftsm.control.controller import FRICTION_FEEDBACK, Controller
from fnftsm.control.methods import method1, method2, method3
from fnftsm.control.observers import make_observer
from fnftsm.control.spaces import Param, ParameterSpace, odd_pairs, split_pq
from fnftsm.dynamics import RobotModel
from fnftsm.errors import InputFileError, ParameterError

__all__ = [
    "CONTROLLER_SPECS",
    "ROBOT_DEFAULTS",
    "ControllerSpec",
    "Param",
    "ParameterSpace",
    "bl_smc",
    "controller_names",
    "ctc_pd",
    "ctc_pid",
    "describe",
    "get_controller",
    "load_params",
    "register",
    "resolve_name",
    "robot_defaults",
    "split_pq",
]


# --- baselines with an observer chosen by name (so that a Case stays names and numbers) -----------------


def ctc_pd(
    robot: RobotModel,
    dt: float | None = None,
    *,
    kp: ArrayLike = 400.0,
    kd: ArrayLike = 40.0,
    c: ArrayLike = 50.0,
    observer: str = "momentum",
    torque_limit: ArrayLike | None = None,
    allow_unstable: bool = False,
    name: str = "ctc_pd",
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
) -> ComputedTorque:
    """Computed-torque PD with the paper's disturbance observer (eq. 18, momentum form, gain ``c`` [1/s]).

    Args:
        robot: nominal model.
        dt: control period [s] or None (continuous time).
        kp: proportional gain [1/s^2].
        kd: derivative gain [1/s].
        c: observer gain [1/s].
        observer: ``"momentum"``, ``"inverse_inertia"`` or ``"none"``.
        torque_limit: effort limit [N m] or None.
        allow_unstable: run even if dt * kd >= 2.
        name: display name.
        friction_compensation: compensate the nominal joint friction (None: when the model declares it).
        friction_feedback: share in [0, 1] of the nominal friction fed back from the measured velocity.
    """
    return ctc_pid(
        robot,
        dt,
        kp=kp,
        kd=kd,
        ki=0.0,
        c=c,
        observer=observer,
        torque_limit=torque_limit,
        allow_unstable=allow_unstable,
        name=name,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )


def ctc_pid(
    robot: RobotModel,
    dt: float | None = None,
    *,
    kp: ArrayLike = 400.0,
    kd: ArrayLike = 40.0,
    ki: ArrayLike = 2000.0,
    c: ArrayLike = 50.0,
    observer: str = "momentum",
    torque_limit: ArrayLike | None = None,
    allow_unstable: bool = False,
    name: str = "ctc_pid",
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
) -> ComputedTorque:
    """Computed-torque PID with the paper's disturbance observer; ``ki`` [1/s^3], the rest as :func:`ctc_pd`."""
    obs = make_observer(observer, robot.nv, c)
    return ComputedTorque(
        robot,
        dt,
        kp=kp,
        kd=kd,
        ki=ki,
        observer=obs,
        torque_limit=torque_limit,
        allow_unstable=allow_unstable,
        name=name,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )


def bl_smc(
    robot: RobotModel,
    dt: float | None = None,
    *,
    lam: ArrayLike = 20.0,
    k: ArrayLike = 5.0,
    phi: ArrayLike = 0.05,
    eta: ArrayLike = 20.0,
    c: ArrayLike = 50.0,
    observer: str = "momentum",
    torque_limit: ArrayLike | None = None,
    allow_unstable: bool = False,
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
) -> Controller:
    """Boundary-layer SMC (:func:`fnftsm.control.boundary_layer_smc`) with the observer of eq. (18).

    Args:
        robot: nominal model.
        dt: control period [s] or None.
        lam: surface slope [1/s].
        k: switching gain [rad/s^2].
        phi: boundary-layer width [rad/s].
        eta: linear reaching gain [1/s].
        c: observer gain [1/s].
        observer: ``"momentum"``, ``"inverse_inertia"`` or ``"none"``.
        torque_limit: effort limit [N m] or None.
        allow_unstable: run a configuration that fails the sampled-data check.
        friction_compensation: compensate the nominal joint friction (None: when the model declares it).
        friction_feedback: share in [0, 1] of the nominal friction fed back from the measured velocity.
    """
    obs = make_observer(observer, robot.nv, c)
    return boundary_layer_smc(
        robot,
        dt,
        lam=lam,
        k=k,
        phi=phi,
        eta=eta,
        observer=obs,
        torque_limit=torque_limit,
        allow_unstable=allow_unstable,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )


_C = Param("c", 5.0, 500.0, log=True)  # observer gain [1/s]
_REACHING = (
    Param("k1", 1.0, 300.0, log=True),
    Param("k2", 1.0, 1000.0, log=True),
    Param("k3", 0.1, 100.0, log=True),
    Param("eps", 0.01, 10.0, log=True),
)
_FRACTIONAL = (
    Param("a", 5.0, 300.0, log=True),
    Param("b", 0.5, 50.0, log=True),
    Param("pq", choices=odd_pairs(), expand=split_pq),
    Param("alpha", 0.05, 0.6),
)


# --- the registry -----------------------------------------------------------------------------------------


def robot_defaults(robot: RobotModel, method: str, dt: float | None) -> dict[str, Any]:
    """The robot-derived default gains of :func:`fnftsm.control.defaults.default_params` as factory keywords.

    The baselines' factories here also carry the observer gain ``c``; it is time-scaled like the
    loop (``c ~ sigma``, docs/robots.md "Default gains"), so ``sigma = 1`` (every example-robot-data
    model at 1 kHz, the paper's arm) gives each factory's own defaults exactly.
    """
    from fnftsm.control import defaults as d

    params = d.default_params(robot, method, dt)
    if "c" not in params:
        sigma = d.gain_scale(robot, dt, d.FASTEST_RATE.get(method, d.REFERENCE_BANDWIDTH)).sigma
        params["c"] = 50.0 * sigma
    return params


#: Hook for default gains, ``f(robot, method, dt) -> {factory keyword: value}``: the robot-derived rule
#: (:func:`robot_defaults`) by default; assign another function to change every build, the held-out
#: "default" score and a tuning study's first trial at once.
ROBOT_DEFAULTS: Callable[[RobotModel, str, float | None], dict[str, Any]] = robot_defaults


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: its name, aliases, factory ``f(robot, dt, **params)`` and parameter space.

    Args:
        name: the canonical name (what results record).
        factory: builds the controller.
        space: the parameters a tuner varies (in space names, see :meth:`ParameterSpace.kwargs`).
        aliases: other accepted names.
        description: one line for ``--help`` and the docs.
    """

    name: str
    factory: Callable[..., Controller]
    space: ParameterSpace
    aliases: tuple[str, ...] = ()
    description: str = ""

    def parameters(self, scheme: str = "oustaloup") -> list[str]:
        """Names of the keyword arguments the factory accepts (besides ``robot`` and ``dt``)."""
        import inspect

        from fnftsm.fractional.factory import SCHEMES

        sig = inspect.signature(self.factory)
        names = {p for p, par in sig.parameters.items() if par.kind == par.KEYWORD_ONLY}
        if self.name in {"method1", "method3"}:
            names |= set(inspect.signature(method1).parameters) - {"robot", "dt", "scheme_options"}
            # method1 sets band, N and refined of its Oustaloup operators itself.
            names |= (set(SCHEMES[scheme][1]) - {"band", "N", "refined"}) if scheme in SCHEMES else set()
            if self.name == "method3":
                names.discard("k3")  # eq. (33) has no k3 s term
        return sorted(names)

    def defaults(self, robot: RobotModel, dt: float | None) -> dict[str, Any]:
        """Default factory keywords for this robot (empty: the factory's own defaults); see ROBOT_DEFAULTS."""
        return dict(ROBOT_DEFAULTS(robot, self.name, dt))

    def check_params(self, params: Mapping[str, Any]) -> None:
        """Raise :class:`ParameterError` naming any keyword the factory does not accept."""
        valid = self.parameters(params.get("scheme", "oustaloup"))
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {', '.join(unknown)} for controller {self.name!r}; "
                f"valid parameters: {', '.join(valid)}"
            )

    def build(self, robot: RobotModel, dt: float | None, **params: Any) -> Controller:
        """The controller with the robot's defaults overridden by ``params`` (factory keywords)."""
        self.check_params(params)
        return self.factory(robot, dt, **{**self.defaults(robot, dt), **params})


CONTROLLER_SPECS: dict[str, ControllerSpec] = {}
_ALIASES: dict[str, str] = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller (or replace one of the same name); its aliases must not name another controller."""
    for alias in (spec.name, *spec.aliases):
        owner = _ALIASES.get(alias)
        if owner is not None and owner != spec.name:
            raise ParameterError(f"controller name {alias!r} is already taken by {owner!r}")
    CONTROLLER_SPECS[spec.name] = spec
    for alias in (spec.name, *spec.aliases):
        _ALIASES[alias] = spec.name
    return spec


def controller_names(*, aliases: bool = False) -> list[str]:
    """Canonical controller names (and, with ``aliases=True``, every accepted name)."""
    return list(_ALIASES) if aliases else list(CONTROLLER_SPECS)


def resolve_name(name: str) -> str:
    """The canonical name of ``name`` (an alias or the name itself); unknown names list the valid ones."""
    try:
        return _ALIASES[name]
    except (KeyError, TypeError):
        valid = ", ".join(
            f"{n} (alias {', '.join(s.aliases)})" if s.aliases else n for n, s in CONTROLLER_SPECS.items()
        )
        raise ParameterError(f"controller {name!r} is unknown; valid controllers: {valid}") from None


def get_controller(name: str) -> ControllerSpec:
    """The :class:`ControllerSpec` registered under ``name`` or one of its aliases."""
    return CONTROLLER_SPECS[resolve_name(name)]


for _spec in (
    ControllerSpec(
        "method1",
        method1,
        ParameterSpace((*_FRACTIONAL, *_REACHING, _C)),
        description="the paper's method 1, eq. (31): fractional NFTSM + super-twisting + NDO",
    ),
    ControllerSpec(
        "method2",
        method2,
        ParameterSpace(
            (Param("lam", 0.1, 50.0, log=True), Param("gamma", 1.05, 1.95), *_REACHING, _C),
        ),
        description="the paper's method 2, eq. (32): integer-order NFTSM + super-twisting + NDO",
    ),
    ControllerSpec(
        "method3",
        method3,
        ParameterSpace((*_FRACTIONAL, *(p for p in _REACHING if p.name != "k3"), _C)),
        description="the paper's method 3, eq. (33): method 1 without the k3 s term",
    ),
    ControllerSpec(
        "ctc_pd",
        ctc_pd,
        ParameterSpace((Param("kp", 10.0, 1e5, log=True), Param("kd", 1.0, 1000.0, log=True), _C)),
        aliases=("ctc", "computed_torque"),
        description="computed-torque PD with the NDO",
    ),
    ControllerSpec(
        "ctc_pid",
        ctc_pid,
        ParameterSpace(
            (
                Param("kp", 10.0, 1e5, log=True),
                Param("kd", 1.0, 1000.0, log=True),
                Param("ki", 1.0, 1e5, log=True),
                _C,
            )
        ),
        description="computed-torque PID with the NDO",
    ),
    ControllerSpec(
        "bl_smc",
        bl_smc,
        ParameterSpace(
            (
                Param("lam", 1.0, 200.0, log=True),
                Param("k", 0.1, 100.0, log=True),
                Param("phi", 1e-3, 1.0, log=True),
                Param("eta", 1.0, 500.0, log=True),
                _C,
            )
        ),
        aliases=("boundary_layer_smc",),
        description="boundary-layer sliding mode control (Slotine) with the NDO",
    ),
):
    register(_spec)


def describe(names: Iterable[str] | None = None) -> str:
    """One line per controller: name, aliases, description (for ``--help`` and the docs)."""
    lines = []
    for n in names or CONTROLLER_SPECS:
        s = get_controller(n)
        alias = f" (alias {', '.join(s.aliases)})" if s.aliases else ""
        lines.append(f"{s.name}{alias}: {s.description}")
    return "\n".join(lines)


def load_params(source: Any, method: str | None = None) -> dict[str, Any]:
    """Controller parameters from a mapping or a JSON file: a ``best.json`` of ``tune`` or a plain object.

    Args:
        source: a mapping, or the path of a JSON file. A ``best.json`` (keys ``method`` and ``params``)
            gives its ``params``; any other object is taken as the parameters themselves.
        method: the controller they are for; a ``best.json`` written for another one is refused.

    Returns:
        The factory keywords.

    Raises:
        ParameterError: the file cannot be read or parsed, is not an object, or was tuned for another method.
    """
    import json
    import os

    if isinstance(source, str | os.PathLike):
        from fnftsm._io import read_input_text

        try:
            data = json.loads(read_input_text(source, "parameter file"))
        except InputFileError:
            raise
        except (OSError, ValueError) as exc:
            raise ParameterError(f"cannot read parameters from {str(source)!r}: {exc}") from exc
    else:
        data = source
    if not isinstance(data, Mapping):
        raise ParameterError(f"parameters {data!r} must be a JSON object name -> value (or a best.json of tune)")
    if "params" in data and "method" in data:
        if method is not None and resolve_name(str(data["method"])) != resolve_name(method):
            raise ParameterError(
                f"{source!r} holds parameters tuned for {data['method']!r}, not {method!r}; "
                f"pass --method {data['method']} or another file"
            )
        data = data["params"]
        if not isinstance(data, Mapping):
            raise ParameterError(f"'params' of {source!r} must be an object name -> value")
    return {str(k): v for k, v in data.items()}

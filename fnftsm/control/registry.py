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
size independent of the robot. Each entry also carries how its gains scale with a robot's time
scale (:mod:`fnftsm.control.defaults`): the reference gains are the factory's defaults.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from fnftsm.control.baselines import ComputedTorque, boundary_layer_smc
from fnftsm.control.controller import Controller
from fnftsm.control.defaults import REFERENCE_BANDWIDTH, gain_scale
from fnftsm.control.methods import method1, method2, method_scheme_options
from fnftsm.control.spaces import Param, ParameterSpace, odd_pairs, split_pq
from fnftsm.dynamics import RobotModel
from fnftsm.errors import InputFileError, ParameterError

__all__ = [
    "CONTROLLER_SPECS",
    "ROBOT_DEFAULTS",
    "ControllerSpec",
    "Param",
    "ParameterSpace",
    "controller_names",
    "default_params",
    "describe",
    "get_controller",
    "load_params",
    "paper_methods",
    "register",
    "resolve_name",
    "same_robot",
    "split_pq",
]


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


def default_params(robot: RobotModel, method: str, dt: float | None) -> dict[str, Any]:
    """Default gains of controller ``method`` (a name or alias) for ``robot`` at period ``dt`` [s], as keywords.

    The controller's reference gains time-scaled by ``sigma`` of :func:`~fnftsm.control.defaults.gain_scale`
    (``gain * sigma ** exponent``; docs/robots.md, "Default gains"): for the paper's arm at 1 kHz the
    paper's gains exactly. ``dt=None``: continuous time.
    """
    spec = get_controller(method)
    gains = spec.gains
    fastest = spec.fastest_rate(gains) if callable(spec.fastest_rate) else spec.fastest_rate
    sigma = gain_scale(robot, dt, fastest).sigma
    return {name: value * sigma ** spec.exponents[name] for name, value in gains.items()}


#: Hook for default gains, ``f(robot, method, dt) -> {factory keyword: value}``: :func:`default_params` by
#: default; assign another function to change every build, the held-out "default" score and a tuning
#: study's first trial at once.
ROBOT_DEFAULTS: Callable[[RobotModel, str, float | None], dict[str, Any]] = default_params


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: its name, factory ``f(robot, dt, **params)``, parameter space and gains.

    Args:
        name: the canonical name (what results record).
        factory: builds the controller.
        space: the parameters a tuner varies (in space names, see :meth:`ParameterSpace.kwargs`).
        exponents: the gains that scale with a robot's time scale sigma, each as ``sigma ** exponent``
            (docs/robots.md, "Default gains"); their reference values are :attr:`gains`.
        fastest_rate: the fastest closed-loop rate of the reference design [rad/s], or a function of
            the reference gains giving it.
        options: keywords this name passes to the factory (overridable), e.g. the observer.
        fixed: keywords this name fixes (not parameters), e.g. method 3's ``k3 = 0``.
        scheme_options: the further keywords the factory accepts for a fractional scheme, or None.
        aliases: other accepted names.
        description: one line for ``--help`` and the docs.
        paper_equation: the paper's equation of the method (the paper's methods only).
    """

    name: str
    factory: Callable[..., Controller]
    space: ParameterSpace
    exponents: Mapping[str, float] = field(default_factory=dict)
    fastest_rate: float | Callable[[Mapping[str, float]], float] = REFERENCE_BANDWIDTH
    options: Mapping[str, Any] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    scheme_options: Callable[[str], Iterable[str]] | None = None
    aliases: tuple[str, ...] = ()
    description: str = ""
    paper_equation: str = ""

    def factory_defaults(self) -> dict[str, Any]:
        """The factory's keyword defaults with this name's options and fixed keywords."""
        sig = inspect.signature(self.factory).parameters
        return {**{k: p.default for k, p in sig.items() if p.default is not p.empty}, **self.options, **self.fixed}

    @property
    def gains(self) -> dict[str, float]:
        """The reference gains (sigma = 1) of :attr:`exponents`: the factory's defaults with this name's options."""
        base = self.factory_defaults()
        return {name: float(base[name]) for name in self.exponents}

    def parameters(self, scheme: str = "oustaloup") -> list[str]:
        """Names of the keyword arguments the factory accepts (besides ``robot`` and ``dt``)."""
        sig = inspect.signature(self.factory)
        names = {p for p, par in sig.parameters.items() if par.kind == par.KEYWORD_ONLY}
        if self.scheme_options is not None:
            names |= set(self.scheme_options(scheme))
        return sorted(names - set(self.fixed))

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
        return self.factory(robot, dt, **{**self.options, **self.defaults(robot, dt), **params, **self.fixed})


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


#: Exponents of the surfaces at the reference design (method 1's alpha of eq. 12, method 2's gamma of eq. 11).
_ALPHA = float(inspect.signature(method1).parameters["alpha"].default)
_GAMMA = float(inspect.signature(method2).parameters["gamma"].default)
#: Method 1's time scaling: its surface (eq. 12) scales as sigma^alpha (docs/robots.md, "Default gains").
_METHOD1 = {"a": _ALPHA, "b": _ALPHA, "k1": 1 + _ALPHA / 2, "k2": 2 + _ALPHA, "k3": 1.0, "eps": _ALPHA, "c": 1.0}
_WITH_NDO = {"observer": "momentum"}  # the baselines run with the paper's observer, as the methods do

for _spec in (
    ControllerSpec(
        "method1",
        method1,
        ParameterSpace((*_FRACTIONAL, *_REACHING, _C)),
        exponents=_METHOD1,
        scheme_options=method_scheme_options,
        description="the paper's method 1, eq. (31): fractional NFTSM + super-twisting + NDO",
        paper_equation="31",
    ),
    ControllerSpec(
        "method2",
        method2,
        ParameterSpace(
            (Param("lam", 0.1, 50.0, log=True), Param("gamma", 1.05, 1.95), *_REACHING, _C),
        ),
        exponents={"lam": -_GAMMA, "k1": 1.0, "k2": 2.0, "k3": 1.0, "eps": 0.0, "c": 1.0},
        description="the paper's method 2, eq. (32): integer-order NFTSM + super-twisting + NDO",
        paper_equation="32",
    ),
    ControllerSpec(
        "method3",
        method1,
        ParameterSpace((*_FRACTIONAL, *(p for p in _REACHING if p.name != "k3"), _C)),
        exponents={k: v for k, v in _METHOD1.items() if k != "k3"},
        options={"name": "method3"},
        fixed={"k3": 0.0},
        scheme_options=method_scheme_options,
        description="the paper's method 3, eq. (33): method 1 without the k3 s term",
        paper_equation="33",
    ),
    ControllerSpec(
        "ctc_pd",
        ComputedTorque,
        ParameterSpace((Param("kp", 10.0, 1e5, log=True), Param("kd", 1.0, 1000.0, log=True), _C)),
        exponents={"kp": 2.0, "kd": 1.0, "c": 1.0},
        options=_WITH_NDO,
        fixed={"ki": 0.0},
        aliases=("ctc", "computed_torque"),
        description="computed-torque PD with the NDO",
    ),
    ControllerSpec(
        "ctc_pid",
        ComputedTorque,
        ParameterSpace(
            (
                Param("kp", 10.0, 1e5, log=True),
                Param("kd", 1.0, 1000.0, log=True),
                Param("ki", 1.0, 1e5, log=True),
                _C,
            )
        ),
        exponents={"kp": 2.0, "kd": 1.0, "ki": 3.0, "c": 1.0},
        options={**_WITH_NDO, "ki": 2000.0},
        description="computed-torque PID with the NDO",
    ),
    ControllerSpec(
        "bl_smc",
        boundary_layer_smc,
        ParameterSpace(
            (
                Param("lam", 1.0, 200.0, log=True),
                Param("k", 0.1, 100.0, log=True),
                Param("phi", 1e-3, 1.0, log=True),
                Param("eta", 1.0, 500.0, log=True),
                _C,
            )
        ),
        exponents={"lam": 1.0, "k": 2.0, "phi": 1.0, "eta": 1.0, "c": 1.0},
        fastest_rate=lambda g: g["eta"] + g["k"] / g["phi"],  # the inner pole of the boundary layer
        options=_WITH_NDO,
        aliases=("boundary_layer_smc",),
        description="boundary-layer sliding mode control (Slotine) with the NDO",
    ),
):
    register(_spec)


def paper_methods() -> tuple[str, ...]:
    """The paper's methods (the controllers with a paper equation), in registration order."""
    return tuple(n for n, s in CONTROLLER_SPECS.items() if s.paper_equation)


def describe(names: Iterable[str] | None = None) -> str:
    """One line per controller: name, aliases, description (for ``--help`` and the docs)."""
    lines = []
    for n in names or CONTROLLER_SPECS:
        s = get_controller(n)
        alias = f" (alias {', '.join(s.aliases)})" if s.aliases else ""
        lines.append(f"{s.name}{alias}: {s.description}")
    return "\n".join(lines)


def same_robot(a: str, b: str) -> bool:
    """Whether two robot specs name the same robot: equal names, or paths of one file."""
    import os

    if a == b:
        return True
    return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)


def load_params(source: Any, method: str | None = None, robot: str | None = None) -> dict[str, Any]:
    """Controller parameters from a mapping or a JSON file: a ``best.json`` of ``tune`` or a plain object.

    Args:
        source: a mapping, or the path of a JSON file. A ``best.json`` (keys ``method`` and ``params``)
            gives its ``params``; any other object is taken as the parameters themselves.
        method: the controller they are for; a ``best.json`` written for another one is refused.
        robot: the robot they are for (a name or URDF path); a ``best.json`` tuned on another robot is
            refused: gains tuned on one robot do not carry over. To use them anyway, copy the ``params``
            object into a file of its own (a plain object names no robot).

    Returns:
        The factory keywords.

    Raises:
        ParameterError: the file cannot be read or parsed, is not an object, or was tuned for another method
            or robot.
    """
    import json
    import os

    if isinstance(source, str | os.PathLike):
        from fnftsm._io import read_input_text

        fix = 'pass the best.json that tune wrote or a JSON file of name -> value, e.g. {"kp": 100}'
        try:
            data = json.loads(read_input_text(source, "parameter file"))
        except InputFileError:
            raise
        except FileNotFoundError as exc:
            raise ParameterError(f"parameter file {str(source)!r} does not exist; {fix}") from exc
        except ValueError as exc:
            raise ParameterError(f"parameter file {str(source)!r} is not valid JSON ({exc}); {fix}") from exc
        except OSError as exc:
            raise ParameterError(
                f"parameter file {str(source)!r} cannot be read ({exc.strerror or exc}); {fix}"
            ) from exc
    else:
        data = source
    if not isinstance(data, Mapping):
        raise ParameterError(f"parameters {data!r} must be a JSON object name -> value (or a best.json of tune)")
    if "params" in data and "method" in data:
        if method is not None and resolve_name(str(data["method"])) != resolve_name(method):
            raise ParameterError(
                f"{str(source)!r} holds parameters tuned for {data['method']!r}, not {method!r}; "
                f"pass --method {data['method']} or another file"
            )
        tuned_on = data.get("robot")
        if robot is not None and isinstance(tuned_on, str) and not same_robot(tuned_on, str(robot)):
            raise ParameterError(
                f"{str(source)!r} holds gains tuned on robot {tuned_on!r}, not {str(robot)!r} (gains do not carry over "
                f"between robots); pass --robot {tuned_on}, tune on {str(robot)!r}, or copy its 'params' object into a "
                "file of its own to use them anyway"
            )
        data = data["params"]
        if not isinstance(data, Mapping):
            raise ParameterError(f"'params' of {str(source)!r} must be an object name -> value")
    return {str(k): v for k, v in data.items()}

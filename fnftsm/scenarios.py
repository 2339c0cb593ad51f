"""Scenarios: named, declared conditions shared by ``tune``, ``compare`` and the Monte Carlo studies.

A :class:`Scenario` says everything about a run except the robot and the controller: reference,
disturbance, plant perturbations (payload, seeded random mass and inertia), measurement noise, torque
limits, control period, duration and the metrics window. :meth:`Scenario.case` turns it into a
:class:`fnftsm.studies.Case` for one robot, controller and pair of seeds; :meth:`Scenario.base_case`
gives the case that :func:`fnftsm.studies.monte_carlo` perturbs::

    from fnftsm.scenarios import get_scenario
    from fnftsm.studies import monte_carlo

    realistic = get_scenario("realistic")
    mc = monte_carlo(realistic.base_case("ur5", "method1"), 32, seed=1, vary_noise=True)

Built in: ``paper`` (the paper's case at 1 kHz, two_link only) and ``realistic``. Users declare their own
in a TOML or JSON file holding the fields of :class:`Scenario` (``base = "realistic"`` starts from a
built-in one); :func:`get_scenario` accepts a name or such a path.
"""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm import _limits
from fnftsm._io import read_input_text
from fnftsm._validation import bounded_count, is_number
from fnftsm.disturbance import MeasurementNoise
from fnftsm.dynamics import Payload, RandomPerturbation
from fnftsm.errors import FnftsmError, ParameterError
from fnftsm.reference import amplitude_within
from fnftsm.studies.case import Case

__all__ = ["SCENARIOS", "Scenario", "default_lock", "get_scenario", "load_scenario", "scenario_seeds"]

#: Seed streams of :func:`scenario_seeds`: tuning and held-out evaluation never share a stream.
STREAMS = {"tuning": 0, "heldout": 1}

_REFERENCES = ("paper", "sinusoid", "hold")


def default_lock(robot: str) -> list[str] | None:
    """Joints locked by default (as the CLI does): Panda's two finger joints, else none."""
    return ["panda_finger_joint1", "panda_finger_joint2"] if robot == "panda" else None


@functools.lru_cache(maxsize=16)
def _robot_info(robot: str, lock: tuple[str, ...] | None) -> tuple[int, str, tuple[float, ...], tuple[Any, ...]]:
    """(nv, end-effector frame, reference posture, (lower, upper, velocity) limits) of a robot."""
    from fnftsm.dynamics import load_robot

    model = load_robot(robot, lock=list(lock) if lock else None, geometry=False)
    home, _ = model.reference_posture()
    lo, hi = model.coordinate_limits()
    limits = (tuple(lo.tolist()), tuple(hi.tolist()), tuple(model.velocity_limit.tolist()))
    return model.nv, model.end_effector_frame(), tuple(home.tolist()), limits


def scenario_seeds(seed: int, n: int, stream: str = "tuning") -> list[tuple[int, int]]:
    """(plant, noise) seeds of samples 0 .. n-1 of a stream (``"tuning"`` or ``"heldout"``).

    Sample ``i`` of stream ``s`` uses ``numpy.random.SeedSequence(seed, spawn_key=(s, i))``: the two
    streams are independent draws of 64-bit seeds (disjoint in practice, and checked where it matters),
    and a larger ``n`` keeps the first samples.
    """
    if int(seed) != seed or seed < 0:
        raise ParameterError(f"seed = {seed!r} must be a non-negative integer")
    if stream not in STREAMS:
        raise ParameterError(f"stream = {stream!r} is unknown; valid streams: {', '.join(STREAMS)}")
    out = []
    for i in range(bounded_count("n", n, _limits.MAX_CASES, f"{stream} cases")):
        ss = np.random.SeedSequence(int(seed), spawn_key=(STREAMS[stream], i))
        state = ss.generate_state(2, dtype=np.uint64)
        out.append((int(state[0]), int(state[1])))
    return out


@dataclass(frozen=True)
class Scenario:
    """Declared conditions of a run, for any robot and controller.

    Args:
        name: the scenario's name.
        description: one line for the docs and the outputs.
        reference: ``"paper"`` (the paper's case, two-joint robots; :func:`fnftsm.paper.paper_case`),
            ``"sinusoid"`` (the CLI's default: per-joint sinusoids about the robot's reference posture,
            :meth:`~fnftsm.RobotModel.reference_posture`) or ``"hold"`` (that posture).
        amplitude: sinusoid amplitude [rad], reduced per joint to stay inside the position limits
            (:func:`fnftsm.reference.amplitude_within`).
        frequency: sinusoid frequency [Hz].
        disturbance: ``{"type": "sinusoidal" | "constant", ...}`` as in :class:`~fnftsm.studies.Case`, or None
            (for ``reference="paper"``: the paper's 3 sin(2 pi t) N m unless given).
        payload: point mass [kg] at the robot's last frame, on the plant only (the controller's model
            does not know it).
        mass: seeded relative bound of each link's mass on the plant (0.1: ±10 %).
        inertia: seeded relative bound of each link's rotational inertia on the plant.
        com: seeded bound of each link's c.o.m. shift per axis [m].
        noise_q: measurement-noise standard deviation on q [rad].
        noise_v: measurement-noise standard deviation on v [rad/s].
        torque_limit: None, ``"urdf"`` (the URDF's effort limits, on the plant) or limits [N m].
        dt: control period [s] (sampled data, one RK4 plant step per period).
        duration: simulated time [s].
        metric_t0: start of the metrics window [s] (RMSE after it).
        robots: the robots the scenario applies to (None: any).
        path: a tool path (``"circle:radius=0.1,period=4,plane=xy"``, a file, or a description) that
            replaces the joint reference by its IK (:mod:`fnftsm.task`), or None.
        frame: the tool frame of ``path`` (default: the robot's last frame).
    """

    name: str
    description: str = ""
    reference: str = "sinusoid"
    amplitude: float = 0.3
    frequency: float = 0.25
    disturbance: dict[str, Any] | None = None
    payload: float = 0.0
    mass: float = 0.0
    inertia: float = 0.0
    com: float = 0.0
    noise_q: float = 0.0
    noise_v: float = 0.0
    torque_limit: Any = None
    dt: float = 1e-3
    duration: float = 10.0
    metric_t0: float = 2.0
    robots: tuple[str, ...] | None = None
    options: dict[str, Any] = field(default_factory=dict)
    path: str | dict[str, Any] | None = None
    frame: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"scenario name = {self.name!r} must be a non-empty string")
        where = f"scenario {self.name!r}"
        if not isinstance(self.description, str):
            raise ParameterError(f"{where}: description = {self.description!r} must be a string")
        if not isinstance(self.reference, str) or self.reference not in _REFERENCES:
            raise ParameterError(f"{where}: reference = {self.reference!r} is unknown; valid: {', '.join(_REFERENCES)}")
        for name in ("amplitude", "frequency", "payload", "mass", "inertia", "com", "noise_q", "noise_v", "metric_t0"):
            value = getattr(self, name)
            if not (is_number(value) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"{where}: {name} = {value!r} must be a finite number >= 0")
        for name in ("dt", "duration"):
            value = getattr(self, name)
            if not (is_number(value) and math.isfinite(value) and value > 0):
                raise ParameterError(f"{where}: {name} = {value!r} must be a positive number")
        if not self.metric_t0 < self.duration:
            raise ParameterError(
                f"{where}: metric_t0 = {self.metric_t0!r} s must lie in [0, duration = {self.duration!r} s); "
                "give a metric_t0 below the duration"
            )
        if self.disturbance is not None and not isinstance(self.disturbance, Mapping):
            raise ParameterError(
                f"{where}: disturbance = {self.disturbance!r} must be a table such as "
                '{type = "sinusoidal", amplitude = 3.0}, or left out'
            )
        if not isinstance(self.options, Mapping):
            raise ParameterError(
                f"{where}: options = {self.options!r} must be a table of simulate keywords, e.g. {{substeps = 2}}"
            )
        object.__setattr__(self, "options", dict(self.options))
        _check_torque_limit(where, self.torque_limit)
        if self.robots is not None:
            robots = (self.robots,) if isinstance(self.robots, str) else self.robots
            if not isinstance(robots, list | tuple) or not robots or not all(isinstance(r, str) and r for r in robots):
                raise ParameterError(
                    f'{where}: robots = {self.robots!r} must be a list of robot names, e.g. robots = ["ur5", '
                    '"panda"] (or left out: any robot)'
                )
            object.__setattr__(self, "robots", tuple(robots))
        if not self.description:
            object.__setattr__(self, "description", describe(self))

    @property
    def randomized(self) -> bool:
        """Whether plants differ by seed (random mass, inertia or c.o.m.)."""
        return bool(self.mass or self.inertia or self.com)

    @property
    def noisy(self) -> bool:
        """Whether the run has measurement noise."""
        return bool(self.noise_q or self.noise_v)

    def check_robot(self, robot: str) -> None:
        """Refuse a robot the scenario does not apply to."""
        if self.robots is not None and robot not in self.robots:
            raise ParameterError(
                f"scenario {self.name!r} applies to {', '.join(self.robots)} only, not {robot!r}; "
                "use --scenario realistic (any robot) or declare your own in a TOML/JSON file"
            )

    def base_case(
        self,
        robot: str,
        controller: str,
        params: Mapping[str, Any] | None = None,
        *,
        plant_seed: int = 0,
        noise_seed: int = 0,
        **overrides: Any,
    ) -> Case:
        """The scenario's :class:`~fnftsm.studies.Case` for one robot and controller.

        Args:
            robot: robot name or URDF path.
            controller: controller name or alias.
            params: controller factory keywords.
            plant_seed: seed of the random plant perturbation (when the scenario has one).
            noise_seed: seed of the measurement noise (when the scenario has noise).
            **overrides: any other Case field (e.g. ``duration``).
        """
        self.check_robot(robot)
        lock = default_lock(robot)
        perturbation: dict[str, Any] = {}
        if self.randomized:
            perturbation["random"] = RandomPerturbation(self.mass, self.inertia, self.com, seed=int(plant_seed))
        if self.payload:
            perturbation["payload"] = [Payload(_robot_info(robot, tuple(lock) if lock else None)[1], self.payload)]
        noise = MeasurementNoise(self.noise_q, self.noise_v, int(noise_seed)) if self.noisy else None
        common: dict[str, Any] = {
            "params": dict(params or {}),
            "perturbation": perturbation,
            "noise": noise,
            "torque_limit": self.torque_limit,
            "duration": self.duration,
            "dt": self.dt,
            "mode": "sampled",
            "metric_t0": self.metric_t0,
            "options": dict(self.options),
            "label": f"{self.name}:{robot}:{controller}",
        }
        if self.path is not None:
            common["path"] = self.path
            common["frame"] = self.frame
        if self.reference == "paper":
            from fnftsm.paper import paper_case

            if robot != "two_link":
                raise ParameterError(f"reference 'paper' is the paper's two-joint arm, not {robot!r}")
            extra = {"disturbance": self.disturbance} if self.disturbance is not None else {}
            return paper_case(controller, **{**common, **extra, **overrides})
        _, _, posture, (lo, hi, vlim) = _robot_info(robot, tuple(lock) if lock else None)
        home = list(posture)  # the robot's reference posture [rad], as the CLI's default reference
        if self.reference == "sinusoid":  # inside the position and velocity limits, as the CLI's default
            amplitude = amplitude_within(home, lo, hi, self.amplitude, velocity_limit=vlim, frequency=self.frequency)
            amplitude = amplitude.tolist()
            reference = {"type": "SinusoidReference", "home": home, "amplitude": amplitude}
            reference["frequency"] = self.frequency
        else:
            reference = {"type": "ConstantReference", "q": home}
        base = {
            "controller": controller,
            "robot": robot,
            "lock": lock,
            "reference": reference,
            "disturbance": self.disturbance,
            **common,
        }
        return Case(**{**base, **overrides})

    def cases(
        self,
        robot: str,
        controller: str,
        params: Mapping[str, Any] | None,
        seeds: list[tuple[int, int]],
        **overrides: Any,
    ) -> list[Case]:
        """One case per (plant, noise) seed pair (see :func:`scenario_seeds`)."""
        return [self.base_case(robot, controller, params, plant_seed=p, noise_seed=n, **overrides) for p, n in seeds]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly description (what outputs and studies record)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["robots"] = None if self.robots is None else list(self.robots)
        return out


def _check_torque_limit(where: str, value: Any) -> None:
    if value is None or value == "urdf":
        return
    values = value if isinstance(value, list | tuple) else [value]
    if isinstance(value, str) or not values or not all(is_number(x) and math.isfinite(x) and x > 0 for x in values):
        raise ParameterError(
            f'{where}: torque_limit = {value!r} must be "urdf" (the URDF\'s effort limits), a positive number or '
            "a list of them [N m], or left out (no limit)"
        )


def _hz(dt: float) -> str:
    rate = 1.0 / dt
    return f"{rate / 1000:g} kHz" if rate >= 1000 else f"{rate:g} Hz"


def describe(s: Scenario) -> str:
    """One line built from a scenario's fields (the description of the built-ins and of files without one)."""
    parts: list[str] = []
    if s.reference == "paper":
        parts.append("the paper's case (section 4): q_ref = (cos pi t, sin pi t)")
        parts.append(_disturbance_text(s.disturbance) if s.disturbance is not None else "3 sin(2 pi t) N m")
    if isinstance(s.torque_limit, str):
        parts.append("URDF effort limits")
    elif s.torque_limit is not None:
        parts.append(f"torque limits {s.torque_limit} N m")
    plant = []
    if s.payload:
        plant.append(f"{s.payload:g} kg payload at the last frame")
    if s.mass and s.mass == s.inertia:
        plant.append(f"seeded ±{100 * s.mass:g} % mass and inertia per link")
    else:
        plant += [
            f"seeded ±{100 * x:g} % {what} per link" for what, x in (("mass", s.mass), ("inertia", s.inertia)) if x
        ]
    if s.com:
        plant.append(f"c.o.m. shifts up to {s.com:g} m")
    if plant:
        parts.append(" and ".join(plant) + " on the plant")
    if s.noisy:
        parts.append(f"noise {s.noise_q:g} rad and {s.noise_v:g} rad/s")
    if s.disturbance is not None and s.reference != "paper":
        parts.append(_disturbance_text(s.disturbance))
    parts.append(_hz(s.dt))
    if s.reference == "sinusoid":
        parts.append(f"sinusoid {s.amplitude:g} rad at {s.frequency:g} Hz")
    elif s.reference == "hold":
        parts.append("holding the posture")
    parts.append(f"{s.duration:g} s, metrics after {s.metric_t0:g} s")
    return ", ".join(parts)


def _disturbance_text(d: Mapping[str, Any]) -> str:
    return f"{d.get('type', '?')} disturbance " + " ".join(f"{k}={v}" for k, v in d.items() if k != "type")


#: Built-in scenarios.
SCENARIOS: dict[str, Scenario] = {
    "paper": Scenario(
        "paper",
        reference="paper",
        robots=("two_link",),
    ),
    "realistic": Scenario(
        "realistic",
        reference="sinusoid",
        amplitude=0.3,
        frequency=0.25,
        payload=1.0,
        mass=0.1,
        inertia=0.1,
        noise_q=1e-4,
        noise_v=1e-2,
        torque_limit="urdf",
        dt=1e-3,
        duration=10.0,
        metric_t0=2.0,
    ),
}


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read a scenario from a TOML or JSON file of :class:`Scenario` fields.

    ``base = "realistic"`` starts from a built-in scenario; ``name`` defaults to the file's stem; the
    description, unless given, is built from the fields (:func:`describe`), so it never keeps a base's
    duration or window.

    Raises:
        ParameterError: the file cannot be read or parsed, or a key is not a field.
    """
    p = Path(path)
    try:
        if p.suffix.lower() == ".toml":
            if sys.version_info >= (3, 11):
                import tomllib
            else:  # pragma: no cover - Python 3.10
                import tomli as tomllib
            data = tomllib.loads(read_input_text(p, "scenario file"))
        elif p.suffix.lower() == ".json":
            data = json.loads(read_input_text(p, "scenario file"))
        else:
            raise ParameterError(f"scenario file {str(p)!r} must end in .toml or .json")
    except FileNotFoundError as exc:
        raise ParameterError(
            f"scenario file {str(p)!r} does not exist; pass a .toml/.json file of Scenario fields or a built-in "
            f"name ({', '.join(SCENARIOS)})"
        ) from exc
    except (OSError, ValueError) as exc:
        if isinstance(exc, FnftsmError):
            raise
        raise ParameterError(f"cannot read scenario file {str(p)!r}: {exc}") from exc
    if not isinstance(data, Mapping):
        raise ParameterError(f"scenario file {str(p)!r} must hold a table/object of scenario fields")
    data = dict(data)
    base_name = data.pop("base", None)
    names = {f.name for f in fields(Scenario)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ParameterError(
            f"unknown scenario field(s) {', '.join(unknown)} in {str(p)!r}; valid: base, {', '.join(sorted(names))}"
        )
    data.setdefault("name", p.stem)
    if base_name is not None:
        if base_name not in SCENARIOS:
            raise ParameterError(f"base = {base_name!r} is unknown; built-in scenarios: {', '.join(SCENARIOS)}")
        # the base's description was built from its own fields: rebuild it unless the file gives one
        data.setdefault("description", "")
        return replace(SCENARIOS[base_name], **data)
    return Scenario(**data)


def get_scenario(name: str | os.PathLike[str] | Scenario) -> Scenario:
    """A built-in scenario by name, or one read from a TOML/JSON file; unknown names list the valid ones."""
    if isinstance(name, Scenario):
        return name
    if isinstance(name, str) and name in SCENARIOS:
        return SCENARIOS[name]
    if Path(name).suffix.lower() in {".toml", ".json"}:
        return load_scenario(name)
    raise ParameterError(
        f"scenario {str(name)!r} is unknown; built-in scenarios: {', '.join(SCENARIOS)}, or the path of a "
        ".toml/.json file of scenario fields"
    )

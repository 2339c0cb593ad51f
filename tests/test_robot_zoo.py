"""The whole example-robot-data set: every name loads and tracks, or is refused at load with the cause and the fix."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm import metrics
from fnftsm.control import ComputedTorque, MomentumObserver, method1
from fnftsm.control.defaults import default_params
from fnftsm.dynamics.loading import robot_catalog
from fnftsm.reference import SinusoidReference
from fnftsm.simulation import simulate

DT = 1e-3  # control period [s]
DURATION = 2.0  # [s]
#: Issue 13's target: worst-joint RMSE after 1 s below 1e-2 rad for method 1 and CTC-PD on every model
#: that runs (0.2 rad, 0.25 Hz sinusoid about the zero posture, nominal = true model, default locks and gains).
RMSE_TARGET = 1e-2  # [rad or m]

CATALOG = robot_catalog()
#: What a refusal must say, by kind: the cause and the fix.
REFUSAL = {
    "floating": ("floating base", "fixed-base robot"),
    "sdf": ("SDF model", "fixed-base robot"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(n for n, k in CATALOG.items() if k != "fixed"))
def test_refused_models_say_cause_and_fix(name: str) -> None:
    """Floating-base and SDF models are refused at load, in one line naming the cause and the fix."""
    cause, fix = REFUSAL[CATALOG[name]]
    with pytest.raises(fnftsm.UnsupportedModelError) as info:
        fnftsm.load_robot(name, geometry=False)
    msg = str(info.value)
    assert cause in msg and fix in msg and "\n" not in msg


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(n for n, k in CATALOG.items() if k == "fixed"))
def test_fixed_base_models_track(name: str) -> None:
    """Each fixed-base model loads with its default locks and tracks within the target with both controllers."""
    robot = fnftsm.load_robot(name, geometry=False)
    ref = SinusoidReference(np.zeros(robot.nv), 0.2, 0.25)
    controllers = {
        "method1": method1(robot, DT, **default_params(robot, "method1", DT)),
        "ctc_pd": ComputedTorque(
            robot, DT, observer=MomentumObserver(robot.nv, 50.0), **default_params(robot, "ctc_pd", DT)
        ),
    }
    worst = {}
    for method, ctrl in controllers.items():
        result = simulate(robot, ctrl, ref, duration=DURATION)
        assert result.metadata["status"] == "complete"
        worst[method] = float(np.max(metrics.rmse(result, t0=1.0)))
    assert max(worst.values()) < RMSE_TARGET, f"{name}: worst-joint RMSE after 1 s {worst}"

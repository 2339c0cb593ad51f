"""Default gains derived from the robot and the control period (fnftsm.control.defaults)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import fnftsm
from fnftsm import metrics
from fnftsm.control import ComputedTorque, MomentumObserver, boundary_layer_smc, method1, method2, method3
from fnftsm.control.defaults import PERIOD_FRACTION, REFERENCE_BANDWIDTH, TOLERANCE, gain_scale
from fnftsm.control.registry import CONTROLLER_SPECS, default_params, get_controller
from fnftsm.reference import SinusoidReference
from fnftsm.simulation import simulate

METHODS = list(CONTROLLER_SPECS)
#: The paper's gains (eqs. 31-33; c: the project's observer default) and the baselines' reference designs.
PAPER_GAINS = {
    "method1": {"a": 60.0, "b": 5.0, "k1": 15.0, "k2": 30.0, "k3": 3.0, "eps": 1.0, "c": 50.0},
    "method2": {"lam": 0.8, "k1": 15.0, "k2": 30.0, "k3": 3.0, "eps": 1.0, "c": 50.0},
    "method3": {"a": 60.0, "b": 5.0, "k1": 15.0, "k2": 30.0, "eps": 1.0, "c": 50.0},
    "ctc_pd": {"kp": 400.0, "kd": 40.0, "c": 50.0},
    "ctc_pid": {"kp": 400.0, "kd": 40.0, "ki": 2000.0, "c": 50.0},
    "bl_smc": {"lam": 20.0, "k": 5.0, "phi": 0.05, "eta": 20.0, "c": 50.0},
}
FACTORIES = {
    "method1": method1,
    "method2": method2,
    "method3": method3,
    "ctc_pd": ComputedTorque,
    "ctc_pid": ComputedTorque,
    "bl_smc": boundary_layer_smc,
}


@pytest.mark.parametrize("method", METHODS)
def test_paper_arm_gets_the_paper_gains_exactly(two_link, method):
    """On the paper's arm at 1 kHz (and in continuous time) every method keeps the paper's gains bit for bit."""
    for dt in (1e-3, None):
        assert default_params(two_link, method, dt) == get_controller(method).gains == PAPER_GAINS[method]


def test_paper_arm_limits(two_link):
    """The paper's arm: the effort rule allows 37.7 rad/s (joint 1: (800 - 232.75) / 39.81 / 0.01), the period 400."""
    gs = gain_scale(two_link, 1e-3)
    M11 = 13.33 + 2 * 8.75 + 8.98  # paper's M11 at q2 = 0 [kg m^2]
    g1 = (12.5 * 0.5 + 8.75 * 1.0 + 8.75 * 1.0) * 9.8  # gravity on joint 1 at q = 0 (paper: 15 g + 8.75 g) [N m]
    np.testing.assert_allclose(gs.effort_limit, math.sqrt((800.0 - g1) / M11 / TOLERANCE), rtol=1e-9)
    np.testing.assert_allclose(gs.period_limit, PERIOD_FRACTION / 1e-3, rtol=1e-12)
    assert gs.sigma == 1.0 and gs.reason == "paper" and gs.limiting_joint == "joint1"


@pytest.mark.parametrize("method", METHODS)
def test_slow_period_scales_by_the_time_scaling_law(ur5, method):
    """At 25 Hz the gains follow e(t) -> e(sigma t); every factory accepts them and passes its stability check."""
    dt = 0.04
    fastest = 120.0 if method == "bl_smc" else 20.0  # eta + k / phi at the reference gains; else the bandwidth
    sigma = PERIOD_FRACTION / dt / fastest
    assert sigma < 1
    p = default_params(ur5, method, dt)
    if method.startswith("ctc"):
        np.testing.assert_allclose([p["kp"], p["kd"]], [400 * sigma**2, 40 * sigma], rtol=1e-12)
        # both poles of each joint's error dynamics move from -20 to -20 sigma rad/s
        np.testing.assert_allclose(np.roots([1, p["kd"], p["kp"]]), [-20 * sigma] * 2, rtol=1e-6)
    elif method == "bl_smc":
        np.testing.assert_allclose(p["eta"] + p["k"] / p["phi"], 120 * sigma, rtol=1e-12)
    elif method in ("method1", "method3"):
        np.testing.assert_allclose(
            [p["a"], p["k3"] if "k3" in p else 0.0], [60 * sigma**0.1, 3 * sigma if "k3" in p else 0.0]
        )
    kwargs = dict(p)
    if method.startswith("ctc") or method == "bl_smc":
        kwargs["observer"] = MomentumObserver(ur5.nv, 50.0 * sigma)
    FACTORIES[method](ur5, dt, **kwargs)


def test_effort_limit_slows_a_weak_robot(tmp_path):
    """A joint whose effort limit leaves little authority after gravity sets sigma, and is named."""
    urdf = fnftsm.dynamics.robots_dir() / "two_link.urdf"
    text = urdf.read_text().replace('effort="800"', 'effort="240"')
    assert text != urdf.read_text()
    path = tmp_path / "weak.urdf"
    path.write_text(text)
    weak = fnftsm.load_robot(path, gravity=9.8, geometry=False)
    gs = gain_scale(weak, 1e-3)
    M11 = 13.33 + 2 * 8.75 + 8.98
    g1 = (12.5 * 0.5 + 8.75 * 1.0 + 8.75 * 1.0) * 9.8
    expected = math.sqrt((240.0 - g1) / M11 / TOLERANCE) / REFERENCE_BANDWIDTH
    np.testing.assert_allclose(gs.sigma, expected, rtol=1e-9)
    assert gs.reason == "effort limit of joint1"
    np.testing.assert_allclose(default_params(weak, "ctc_pd", 1e-3)["kp"], 400 * expected**2, rtol=1e-12)


def test_scaled_gains_run_where_the_paper_gains_diverge(ur5):
    """At dt = 60 ms the paper's CTC gains (kd dt = 2.4 > 2) diverge; the scaled defaults track the sinusoid."""
    dt = 0.06
    ref = SinusoidReference(np.zeros(ur5.nv), 0.2, 0.25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paper = ComputedTorque(ur5, dt, observer=MomentumObserver(ur5.nv, 50.0), allow_unstable=True)
        with pytest.raises(fnftsm.errors.SimulationDiverged):
            simulate(ur5, paper, ref, duration=3.96)
    sigma = gain_scale(ur5, dt).sigma
    ctrl = ComputedTorque(ur5, dt, observer=MomentumObserver(ur5.nv, 50.0 * sigma), **default_params(ur5, "ctc_pd", dt))
    result = simulate(ur5, ctrl, ref, duration=3.96)
    assert float(np.max(metrics.rmse(result, t0=2.0))) < 1e-2


def test_unknown_method_lists_valid(two_link):
    """An unknown method name lists the valid ones; a bad dt is a ParameterError."""
    with pytest.raises(fnftsm.errors.ParameterError, match=r"method1.*bl_smc"):
        default_params(two_link, "pid", 1e-3)
    with pytest.raises(fnftsm.errors.ParameterError, match="dt"):
        default_params(two_link, "method1", -1.0)
    assert default_params(two_link, "computed_torque", 1e-3) == PAPER_GAINS["ctc_pd"]

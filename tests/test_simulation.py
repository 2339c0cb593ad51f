"""The simulator: modes, sampled-data effects, divergence handling, manifolds."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm.control import ComputedTorque, method1
from fnftsm.disturbance import ConstantDisturbance, MeasurementNoise, SinusoidalDisturbance
from fnftsm.reference import ConstantReference, PaperReference, SinusoidReference
from fnftsm.simulation import simulate


def test_rk4_plant_matches_adaptive_integration(two_link):
    """The sampled-data plant (RK4, torque held) agrees with solve_ivp on the same held torques (error O(h^4))."""
    from scipy.integrate import solve_ivp

    ctrl = ComputedTorque(two_link, 1e-3)
    r = simulate(two_link, ctrl, PaperReference(), duration=0.5, q0=[0.1, 0.9], v0=[0.0, 0.0])
    y = np.concatenate([r.q[0], r.v[0]])
    for k in range(100):
        tau = r.tau[k]

        def f(t, s, tau=tau):
            return np.concatenate([s[2:], two_link.forward_dynamics(s[:2], s[2:], tau)])

        y = solve_ivp(f, (r.t[k], r.t[k + 1]), y, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(np.concatenate([r.q[100], r.v[100]]), y, atol=1e-8)


def test_result_layout_and_metadata(two_link):
    """Arrays are time-major with one row per control period; metadata names robot, controller, mode, versions."""
    r = simulate(two_link, method1(two_link, 1e-3), PaperReference(), duration=0.2, q0=[0, 1], v0=[3, 0])
    assert r.t.shape == (201,) and r.q.shape == (201, 2) and r.tau.shape == (201, 2)
    np.testing.assert_allclose(np.diff(r.t), 1e-3, rtol=1e-9)
    md = r.metadata
    assert md["robot"] == "two_link" and md["controller"] == "method1" and md["mode"] == "sampled"
    assert md["robot_spec"]["robot"] == "two_link" and md["versions"]["pin"]
    assert {"dalpha_e", "bracket"} <= set(r.signals)
    np.testing.assert_allclose(r.e, r.q_ref - r.q, atol=1e-15)


def test_torque_saturation_from_urdf(two_link):
    """torque_limit='urdf' clips the applied torque to the URDF's effort limits; tau_cmd keeps the request."""
    r = simulate(
        two_link, method1(two_link, 1e-3), PaperReference(), duration=0.3, q0=[0, 1], v0=[3, 0], torque_limit="urdf"
    )
    assert np.all(np.abs(r.tau) <= two_link.effort_limit + 1e-12)
    assert np.abs(r.tau_cmd).max() > 1e4  # the RL kick at t = 0 is requested...
    assert np.abs(r.tau[0]).max() == pytest.approx(800.0)  # ...and clipped


def test_noise_is_seeded(two_link):
    """Measurement noise is reproducible by seed and changes the run."""
    kw = dict(duration=0.3, q0=[0, 1], v0=[3, 0])
    a = simulate(two_link, method1(two_link, 1e-3), PaperReference(), noise=MeasurementNoise(1e-3, 1e-2, 5), **kw)
    b = simulate(two_link, method1(two_link, 1e-3), PaperReference(), noise=MeasurementNoise(1e-3, 1e-2, 5), **kw)
    c = simulate(two_link, method1(two_link, 1e-3), PaperReference(), **kw)
    np.testing.assert_array_equal(a.q, b.q)
    assert np.abs(a.q - c.q).max() > 1e-6


def test_delay_shifts_the_measurement(two_link):
    """A delay of k samples makes the controller act on the state k periods old (first command identical)."""
    ref = ConstantReference([0.5, 0.5])
    a = simulate(two_link, ComputedTorque(two_link, 1e-3), ref, duration=0.05, q0=[0.0, 0.0], delay=5)
    b = simulate(two_link, ComputedTorque(two_link, 1e-3), ref, duration=0.05, q0=[0.0, 0.0])
    np.testing.assert_allclose(a.tau[:6], np.broadcast_to(b.tau[0], (6, 2)), rtol=1e-12)
    assert np.abs(a.tau[6] - a.tau[0]).max() > 0


def test_substeps_refine_the_plant(two_link):
    """More RK4 substeps change the plant result by less than the RK4 error (second-order check)."""
    kw = dict(duration=0.5, q0=[0.2, 0.8], v0=[0.0, 0.0])
    one = simulate(two_link, ComputedTorque(two_link, 1e-3), PaperReference(), **kw)
    four = simulate(two_link, ComputedTorque(two_link, 1e-3), PaperReference(), substeps=4, **kw)
    np.testing.assert_allclose(one.q, four.q, atol=1e-6)


def test_divergence_keeps_partial_result_sampled(two_link):
    """A diverging sampled run raises SimulationDiverged with the time, the check and the run so far."""
    with pytest.warns(fnftsm.FnftsmWarning):
        ctrl = method1(two_link, 1e-3, scheme="gl", allow_unstable=True)
    with pytest.raises(fnftsm.SimulationDiverged) as info:
        simulate(two_link, ctrl, PaperReference(), duration=2.0, q0=[0, 1], v0=[3, 0], max_speed=100.0)
    err = info.value
    assert "max_speed" in err.check or "non-finite" in err.check
    assert "t = " in str(err) and err.result.metadata["status"] == "diverged"
    assert err.result.t[-1] == pytest.approx(err.time) and err.result.t[-1] < 2.0
    assert err.result.metadata["diverged_at_s"] == pytest.approx(err.time)


def test_divergence_keeps_partial_result_continuous(two_link):
    """A continuous run that blows up stops at the event with the computed part returned."""
    ctrl = ComputedTorque(two_link, None, kp=400.0, kd=40.0)
    # a huge constant disturbance the PD loop cannot hold: the arm spins up past max_speed
    with pytest.raises(fnftsm.SimulationDiverged) as info:
        simulate(
            two_link,
            ctrl,
            ConstantReference([0.0, 0.0]),
            duration=5.0,
            mode="continuous",
            disturbance=ConstantDisturbance(2, [1e5, 0.0]),
            max_speed=50.0,
        )
    err = info.value
    assert err.result is not None and 0 < err.time < 5.0
    assert err.result.t[-1] <= err.time + 1e-9 and len(err.result) >= 2


@pytest.mark.parametrize("mode", ["sampled", pytest.param("continuous", marks=pytest.mark.slow)])
def test_continuous_joints_track(kinova, mode):
    """Kinova (three continuous joints, nq = 9, nv = 6) tracks a reference that crosses ±pi on a continuous joint.

    The disturbance is scaled to each joint's inertia (5 rad/s^2 equivalent): the Kinova's wrists have
    M_jj ~ 1e-3 kg m^2, so a fixed torque would test the wrists' inertia, not the manifold handling.
    """
    home = np.zeros(6)
    home[0] = np.pi - 0.1  # joint 1 is continuous: the reference wraps through pi
    ref = SinusoidReference(home, amplitude=[0.3, 0.2, 0.2, 0.2, 0.2, 0.2], frequency=0.25)
    ctrl = method1(kinova, 1e-3 if mode == "sampled" else None)
    amplitude = 5.0 * np.diag(kinova.mass_matrix(kinova.configuration(home)))  # [N m]
    r = simulate(kinova, ctrl, ref, duration=2.0, mode=mode, disturbance=SinusoidalDisturbance(6, amplitude, 1.0))
    assert r.q.shape[1] == 9
    assert np.abs(r.e[r.t > 1.0]).max() < 1e-2
    # the configuration stays on the manifold: (cos, sin) pairs of unit norm
    np.testing.assert_allclose(np.hypot(r.q[:, 0], r.q[:, 1]), 1.0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mode": "euler"}, "mode = 'euler' must be 'sampled' or 'continuous'"),
        ({"duration": -1.0}, "duration = -1.0"),
        ({"dt": 2e-3}, "differs from the controller's period"),
        ({"delay": 1.5}, "delay = 1.5 must be a non-negative integer"),
        ({"torque_limit": "max"}, "torque_limit = 'max'"),
        ({"mode": "continuous", "noise": MeasurementNoise(1e-3)}, "noise and delay are sampled-data effects"),
    ],
)
def test_bad_arguments(two_link, kwargs, match):
    """Bad simulate() arguments raise ParameterError naming the value and the rule."""
    kwargs.setdefault("duration", 0.1)
    with pytest.raises(fnftsm.ParameterError, match=match):
        simulate(two_link, ComputedTorque(two_link, 1e-3), PaperReference(), **kwargs)


def test_mismatched_plant(two_link, ur5):
    """A plant and a controller built for different robots are refused."""
    with pytest.raises(fnftsm.ParameterError, match="build both from the same robot"):
        simulate(ur5, ComputedTorque(two_link, 1e-3), PaperReference(), duration=0.1)

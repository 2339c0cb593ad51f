"""The simulator: modes, sampled-data effects, divergence handling, manifolds."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm.control import ComputedTorque, method1
from fnftsm.disturbance import ConstantDisturbance, MeasurementNoise, SinusoidalDisturbance
from fnftsm.errors import ParameterError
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
    with pytest.warns(fnftsm.errors.FnftsmWarning):
        ctrl = method1(two_link, 1e-3, scheme="gl", allow_unstable=True)
    with pytest.raises(fnftsm.errors.SimulationDiverged) as info:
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
    with pytest.raises(fnftsm.errors.SimulationDiverged) as info:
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
    ctrl = ComputedTorque(two_link, None if kwargs.get("mode") == "continuous" else 1e-3)
    with pytest.raises(fnftsm.errors.ParameterError, match=match):
        simulate(two_link, ctrl, PaperReference(), **kwargs)


def test_mismatched_plant(two_link, ur5):
    """A plant and a controller built for different robots are refused."""
    with pytest.raises(fnftsm.errors.ParameterError, match="build both from the same robot"):
        simulate(ur5, ComputedTorque(two_link, 1e-3), PaperReference(), duration=0.1)


def test_rk4_with_disturbance_on_continuous_joints(tmp_path):
    """RK4 on the manifold, disturbance at the stage times, matches solve_ivp (prismatic + continuous joint)."""
    from scipy.integrate import solve_ivp

    from fnftsm.disturbance import FunctionDisturbance

    from .test_loading import GOOD_URDF

    path = tmp_path / "robot.urdf"
    path.write_text(GOOD_URDF)
    robot = fnftsm.load_robot(path)
    ctrl = ComputedTorque(robot, 1e-3, kp=100.0, kd=20.0)
    dist = FunctionDisturbance(lambda t, q, v: np.array([2.0 * np.sin(7 * t), 0.5 * np.cos(5 * t)]), nv=2)
    ref = SinusoidReference([0.0, 3.0], amplitude=[0.2, 0.8], frequency=0.5)
    r = simulate(robot, ctrl, ref, duration=0.2, q0=robot.configuration([0.1, 3.1]), disturbance=dist)
    theta = robot.coordinates(r.q[0])
    y = np.concatenate([theta, r.v[0]])
    for k in range(200):
        tau = r.tau[k]

        def f(t, s, tau=tau):
            q = robot.configuration(s[:2])
            return np.concatenate([s[2:], robot.forward_dynamics(q, s[2:], tau + dist(t, q, s[2:]))])

        y = solve_ivp(f, (r.t[k], r.t[k + 1]), y, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(robot.difference(r.q[200], robot.configuration(y[:2])), 0.0, atol=1e-9)
    np.testing.assert_allclose(r.v[200], y[2:], atol=1e-8)


def test_shared_plant_and_controller_model(two_link):
    """Using the same RobotModel as plant and nominal gives bit-identical results to using a copy."""
    kw = dict(duration=0.5, q0=[0, 1], v0=[3, 0], disturbance=SinusoidalDisturbance(2, 3, 1))
    a = simulate(two_link, method1(two_link, 1e-3), PaperReference(), **kw)
    b = simulate(two_link.copy(), method1(two_link, 1e-3), PaperReference(), **kw)
    np.testing.assert_array_equal(a.q, b.q)


def test_continuous_controller_refused_in_sampled_mode(two_link):
    """A controller built with dt=None cannot run sampled (its operators have no period)."""
    with pytest.raises(fnftsm.errors.ParameterError, match="built for continuous time"):
        simulate(two_link, method1(two_link, None), PaperReference(), duration=0.1, dt=1e-3)


def test_sampled_controller_in_continuous_mode_warns(two_link):
    """A controller built for a period and simulated in continuous time warns about its band."""
    with pytest.warns(fnftsm.errors.FnftsmWarning, match="built for sampled data"):
        simulate(two_link, ComputedTorque(two_link, 1e-3), PaperReference(), duration=0.05, mode="continuous")


def test_torque_limit_is_per_run(two_link):
    """A limit passed to one simulate() call does not leak into the next, and metadata records the limit in effect."""
    ctrl = method1(two_link, 1e-3)
    kw = dict(duration=0.1, q0=[0, 1], v0=[3, 0])
    limited = simulate(two_link, ctrl, PaperReference(), torque_limit="urdf", **kw)
    free = simulate(two_link, ctrl, PaperReference(), **kw)
    assert np.abs(limited.tau).max() <= 800.0 and np.abs(free.tau).max() > 1e4
    assert free.metadata["torque_limit_Nm"] is None and ctrl.torque_limit is None


def test_scalar_disturbance_function_acts_on_every_joint(two_link):
    """A scalar function disturbance (the paper writes tau_d as a scalar) is applied to each joint."""
    r = simulate(
        two_link,
        ComputedTorque(two_link, 1e-3),
        PaperReference(),
        duration=0.1,
        disturbance=lambda t, q, v: 3.0 * np.sin(2 * np.pi * t),
    )
    np.testing.assert_allclose(r.tau_dist[:, 0], r.tau_dist[:, 1])
    np.testing.assert_allclose(r.tau_dist[:, 0], 3.0 * np.sin(2 * np.pi * r.t), atol=1e-12)


def test_bad_disturbance_shape(two_link):
    """A disturbance returning the wrong shape is refused before the run."""
    with pytest.raises(fnftsm.errors.ShapeError, match=r"disturbance\(t, q, v\) must have shape \(2,\)"):
        simulate(
            two_link,
            ComputedTorque(two_link, 1e-3),
            PaperReference(),
            duration=0.1,
            disturbance=lambda t, q, v: np.zeros(3),
        )


def test_continuous_nan_keeps_partial_result(two_link):
    """A continuous run whose dynamics turn NaN raises SimulationDiverged with the logged part kept."""
    ctrl = ComputedTorque(two_link, None)
    with pytest.raises(fnftsm.errors.SimulationDiverged) as info:
        simulate(
            two_link,
            ctrl,
            ConstantReference([0.0, 0.0]),
            duration=2.0,
            mode="continuous",
            disturbance=lambda t, q, v: np.array([np.nan if t > 0.5 else 0.0, 0.0]),
        )
    err = info.value
    assert "non-finite" in err.check and err.time > 0.5
    assert len(err.result) > 100 and err.result.t[-1] < err.time


def test_keyboard_interrupt_keeps_partial_result(two_link):
    """A KeyboardInterrupt (SIGINT) stops the sampled loop at the current step with the partial Result."""

    def dist(t, q, v):
        if t >= 0.05:
            raise KeyboardInterrupt
        return np.zeros(2)

    with pytest.raises(fnftsm.errors.SimulationInterrupted) as info:
        simulate(two_link, method1(two_link, 1e-3), PaperReference(), duration=1.0, disturbance=dist)
    err = info.value
    res = err.result
    assert res.metadata["status"] == "interrupted"
    # the plant step over [0.049, 0.05] s evaluates the disturbance at 0.05 s (its last RK4 stage) and is
    # interrupted there: the samples up to 0.049 s are complete and kept
    np.testing.assert_allclose(res.t[-1], 0.049, rtol=0, atol=1e-12)
    assert err.time == pytest.approx(0.049) and err.signal_name == "SIGINT"
    assert np.all(np.isfinite(res.q)) and len(res.t) == 50


class _Forgetful(ComputedTorque):
    """Declares a signal that only its sampled step sets."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.signal_names = (*self.signal_names, "kp_e")

    def _step(self, t, q, v, ref, lim):
        tau = super()._step(t, q, v, ref, lim)
        self.signals["kp_e"] = self.surface.kp * (ref[0] - q)
        return tau


class _Logged(_Forgetful):
    """A controller that declares one more signal, set in both modes (its own sampled step: composed parts)."""

    def cont_law(self, x, e, de, a_ref, v, M0, C0, G0):
        tau, dx, signals = super().cont_law(x, e, de, a_ref, v, M0, C0, G0)
        return tau, dx, {**signals, "kp_e": self.surface.kp * e}


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_declared_signals_reach_the_result(two_link, mode):
    """Every signal a controller declares is logged the same way in both modes: fields by name, the rest in signals.

    A custom controller's own signal (``kp_e``) is kept in continuous mode too, and only declared ones are.
    """
    ctrl = _Logged(two_link, 1e-3 if mode == "sampled" else None)
    if mode == "sampled":
        assert ctrl.path == "composed" and "_step" in ctrl.path_reason
    ref = SinusoidReference(np.zeros(2), 0.2, 0.5)
    res = simulate(two_link, ctrl, ref, duration=0.05, mode=mode)
    np.testing.assert_allclose(res.signals["kp_e"], 400.0 * res.e, rtol=1e-12, atol=1e-12)
    assert set(res.signals) == {"kp_e", "u"}
    assert "s" in ctrl.signal_names and not np.all(res.s == 0.0)  # computed torque's PD surface is declared
    assert res.tau_cmd.shape == res.tau.shape


def test_continuous_run_refuses_an_undeclared_signal_at_once(two_link):
    """A signal declared but never set by the continuous-time law is refused before integrating, by name."""
    ctrl = _Forgetful(two_link, None)
    with pytest.raises(ParameterError, match=r"declares the signals kp_e in signal_names.*mode='sampled'"):
        simulate(two_link, ctrl, SinusoidReference(np.zeros(2), 0.2, 0.5), duration=0.05, mode="continuous")


def test_step_unchecked_uses_the_limit_it_is_given(two_link):
    """step_unchecked saturates to the limit passed in, not the controller's own (none here)."""
    ctrl = method1(two_link, 1e-3)
    q, v = np.array([0.0, 1.0]), np.array([3.0, 0.0])
    ref = PaperReference().evaluate(0.0)
    ctrl.reset(0.0, q, v, ref)
    tau = ctrl.step_unchecked(0.0, q, v, ref, np.array([1.0, 2.0]))
    assert ctrl.torque_limit is None
    assert np.all(np.abs(tau) <= [1.0, 2.0]) and np.max(np.abs(ctrl.signals["tau_cmd"])) > 2.0


def test_import_is_light():
    """``import fnftsm`` (and its CLI module) loads neither matplotlib, meshcat nor numba.

    numba is imported when a sampled run or a compiled controller is built: a refused or
    listing-only CLI call stays small and quick.
    """
    import subprocess
    import sys

    heavy = "('matplotlib', 'meshcat', 'numba')"
    code = f"import sys, fnftsm, fnftsm.cli; print(sorted(m for m in {heavy} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_a_real_sigint_keeps_the_partial_run_in_both_modes(two_link, mode):
    """A real SIGINT during a run ends it at the current step (sampled) or solver step (continuous).

    The run raises SimulationInterrupted with the samples so far, marked "interrupted", and the
    process's own SIGINT handler is back in place afterwards.
    """
    import os
    import signal

    sent = []

    def dist(t, q, v):
        if t >= 0.3 and not sent:
            sent.append(t)
            os.kill(os.getpid(), signal.SIGINT)
        return np.zeros(2)

    before = signal.getsignal(signal.SIGINT)
    dt = 1e-3 if mode == "sampled" else None
    with pytest.raises(fnftsm.errors.SimulationInterrupted) as info:
        simulate(two_link, method1(two_link, dt), PaperReference(), duration=2.0, mode=mode, disturbance=dist)
    res = info.value.result
    assert signal.getsignal(signal.SIGINT) is before
    assert info.value.signal_name == "SIGINT" and res.metadata["status"] == "interrupted"
    assert 0.25 <= res.t[-1] <= 0.5 and res.t[-1] == pytest.approx(info.value.time)
    assert np.all(np.isfinite(res.q)) and np.all(np.diff(res.t) > 0)


def test_reference_configurations_on_continuous_joints(kinova):
    """The sampled loop maps the reference's coordinates to configurations as `RobotModel.configuration` does."""
    ref = SinusoidReference(np.zeros(kinova.nv), 0.4, 0.5)
    res = simulate(kinova, method1(kinova, 1e-3), ref, duration=0.05)
    expected = np.array([kinova.configuration(ref.evaluate(float(t))[0]) for t in res.t])
    np.testing.assert_array_equal(res.q_ref, expected)  # the same Pinocchio call, bit for bit
    assert kinova.nq > kinova.nv


class _NaNReference(SinusoidReference):
    def evaluate_many(self, t):
        q, v, a = super().evaluate_many(t)
        q[np.asarray(t) > 0.0105] = np.nan
        return q, v, a


def test_non_finite_reference_is_refused(two_link):
    """A reference giving NaN is refused before the run, naming the first bad time."""
    from fnftsm.errors import ParameterError

    ref = _NaNReference(np.zeros(2), 0.3, 0.5)
    with pytest.raises(ParameterError, match=r"non-finite q_ref at t = 0\.011 s"):
        simulate(two_link, method1(two_link, 1e-3), ref, duration=0.05)

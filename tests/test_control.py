"""Controllers: parts against hand-computed values, closed-loop behaviour, validation."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm.control import (
    BoundaryLayer,
    ComputedTorque,
    FractionalNFTSMSurface,
    InverseInertiaObserver,
    LinearSurface,
    MomentumObserver,
    NFTSMSurface,
    SuperTwisting,
    boundary_layer_smc,
    method1,
    method2,
    method3,
)
from fnftsm.disturbance import ConstantDisturbance, SinusoidalDisturbance
from fnftsm.errors import StabilityOverrideWarning
from fnftsm.fractional import derivative
from fnftsm.metrics import first_reach_time, rmse
from fnftsm.reference import PaperReference, SinusoidReference
from fnftsm.simulation import simulate

PAPER_Q0 = [0.0, 1.0]  # [q1, q2] from the paper's [q1 q1' q2 q2'] = [0 3 1 0] (docs/theory.md)
PAPER_V0 = [3.0, 0.0]


def paper_run(arm, ctrl, mode="sampled", duration=4.0):
    return simulate(
        arm,
        ctrl,
        PaperReference(),
        duration=duration,
        q0=PAPER_Q0,
        v0=PAPER_V0,
        mode=mode,
        disturbance=SinusoidalDisturbance(2, 3.0, 1.0),
    )


# ---------------------------------------------------------------- parts, by hand
def test_fractional_surface_by_hand():
    """Eq. (12) and the bracket of eq. (28) match hand-computed values (identity D operators checked by value)."""
    d_a = derivative(0.1, 1e-3, scheme="gl", semantics="rl", channels=2)
    d_1 = derivative(0.9, 1e-3, scheme="gl", semantics="rl", channels=2)
    s = FractionalNFTSMSurface(2, d_a, d_1, a=60, b=5, p=3, q=5)
    e, de = np.array([0.2, -0.1]), np.array([0.5, 0.3])
    val = s.value(e, de)
    # first GL sample: D^0.1 e = h^-0.1 e
    dalpha = 1e-3**-0.1 * e
    expected = dalpha + 60 * e + 5 * np.abs(e) ** (5 / 3) * np.sign(e)
    np.testing.assert_allclose(val, expected, rtol=1e-12)
    reach = np.array([1.0, 2.0])
    s.control(e, de, reach)
    bracket = reach + 60 * de + 5 * (5 / 3) * np.abs(e) ** (2 / 3) * de
    np.testing.assert_allclose(s.last_bracket, bracket, rtol=1e-12)


def test_paper_literal_sign_variant():
    """paper_literal=True multiplies the terminal-derivative term by sign(e) (docs/theory.md)."""
    mk = lambda lit: FractionalNFTSMSurface(  # noqa: E731
        1,
        derivative(0.1, 1e-3, scheme="gl", channels=1),
        derivative(0.9, 1e-3, scheme="gl", channels=1),
        paper_literal=lit,
    )
    e, de, r = np.array([-0.3]), np.array([0.4]), np.array([0.0])
    correct, literal = mk(False), mk(True)
    correct.control(e, de, r)
    literal.control(e, de, r)
    term = 5 * (5 / 3) * 0.3 ** (2 / 3) * 0.4
    np.testing.assert_allclose(correct.last_bracket, 60 * 0.4 + term, rtol=1e-12)
    np.testing.assert_allclose(literal.last_bracket, 60 * 0.4 - term, rtol=1e-12)


def test_nftsm_surface_by_hand():
    """Eq. (11) and method 2's correction of eq. (32)."""
    s = NFTSMSurface(2, lam=0.8, gamma=1.5)
    e, de = np.array([0.1, -0.2]), np.array([-0.4, 0.9])
    np.testing.assert_allclose(s.value(e, de), e + 0.8 * np.abs(de) ** 1.5 * np.sign(de), rtol=1e-12)
    r = np.array([0.5, -0.5])
    np.testing.assert_allclose(s.control(e, de, r), np.abs(de) ** 0.5 * np.sign(de) / 1.2 + r, rtol=1e-12)


def test_linear_surface_by_hand():
    """S = de + Lambda e and u = R + Lambda de."""
    s = LinearSurface(2, lam=[2.0, 3.0])
    np.testing.assert_allclose(s.value(np.array([1.0, 1.0]), np.array([0.5, 0.0])), [2.5, 3.0])
    np.testing.assert_allclose(s.control(np.array([1.0, 1.0]), np.array([0.5, 0.0]), np.array([1.0, 1.0])), [2.0, 1.0])


def test_super_twisting_by_hand():
    """Eq. (16) k1 |s|^(1/2) tanh(s) + ∫ k2 tanh(s) + k3 s, integral accumulated per period; eq. (14) with sign."""
    law = SuperTwisting(2, 15, 30, 3)
    s = np.array([0.25, -4.0])
    np.testing.assert_allclose(law.value(s), 15 * np.sqrt(np.abs(s)) * np.tanh(s) + 3 * s, rtol=1e-12)
    law.advance(s, 0.01)
    law.advance(s, 0.01)
    np.testing.assert_allclose(law.integral, 2 * 0.01 * 30 * np.tanh(s), rtol=1e-12)
    sign_law = SuperTwisting(1, 15, 30, 0, smooth=False)
    np.testing.assert_allclose(sign_law.value(np.array([0.04])), [15 * 0.2], rtol=1e-12)
    layer = SuperTwisting(1, 15, 30, 0, eps=0.1)
    np.testing.assert_allclose(layer.value(np.array([0.04])), [15 * 0.2 * np.tanh(0.4)], rtol=1e-12)


def test_boundary_layer_by_hand():
    """R = k sat(s / phi) + eta s."""
    law = BoundaryLayer(2, k=5, phi=0.1, eta=2)
    np.testing.assert_allclose(law.value(np.array([0.05, -1.0])), [2.5 + 0.1, -5 - 2.0])


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"p": 3, "q": 7}, r"q/p = 2\.33333 must satisfy 1 < q/p < 2 \(got p=3, q=7"),
        ({"p": 2, "q": 3}, "p = 2 must be a positive odd integer"),
        ({"p": 5, "q": 3}, r"q/p = 0\.6 must satisfy"),
        ({"alpha": 1.2}, "alpha = 1.2 must satisfy 0 < alpha < 1"),
        ({"a": -1.0}, r"a = \[-1.0, -1.0\] must be > 0"),
        ({"k1": 0.0}, "k1 = .* must be > 0"),
        ({"k3": -1.0}, "k3 = .* must be >= 0"),
        ({"c": 0.0}, "c = .* must be > 0"),
        ({"a": [1.0, 2.0, 3.0]}, r"a must have shape \(2,\)"),
        ({"semantics": "grunwald"}, "semantics = 'grunwald' must be 'rl'"),
        ({"observer": "kalman"}, "observer = 'kalman' is unknown"),
        ({"scheme": "gl"}, "no continuous-time form"),
    ],
)
def test_invalid_parameters_name_the_rule(two_link, kwargs, match):
    """Invalid parameters raise ParameterError (or ShapeError) messages that name the value and the rule."""
    with pytest.raises((fnftsm.errors.ParameterError, fnftsm.errors.ShapeError), match=match):
        method1(two_link, None, **kwargs)


def test_gamma_rule(two_link):
    """Method 2 needs 1 < gamma < 2."""
    with pytest.raises(fnftsm.errors.ParameterError, match=r"gamma = 2\.5 must satisfy 1 < gamma < 2"):
        method2(two_link, 1e-3, gamma=2.5)


def test_method3_has_no_k3(two_link):
    """Method 3 refuses k3 (eq. 33 has none)."""
    with pytest.raises(fnftsm.errors.ParameterError, match="method3 has no k3"):
        method3(two_link, 1e-3, k3=1.0)


def test_step_checks_shapes(two_link):
    """Step() names wrong shapes and non-finite states."""
    c = method1(two_link, 1e-3)
    ref = PaperReference().evaluate(0.0)
    c.reset(0.0, PAPER_Q0, PAPER_V0, ref)
    with pytest.raises(fnftsm.errors.ShapeError, match=r"q must have shape \(2,\)"):
        c.step(0.0, [0.0], PAPER_V0, ref)
    with pytest.raises(fnftsm.errors.NonFiniteError):
        c.step(0.0, PAPER_Q0, [np.nan, 0.0], ref)


# ---------------------------------------------------------------- stability check
def test_gl_method1_is_refused_with_numbers(two_link):
    """Method 1 with full-memory GL at h = 1e-3 is refused, and the message gives the numbers and a fix."""
    with pytest.raises(fnftsm.errors.StabilityError) as info:
        method1(two_link, 1e-3, scheme="gl")
    msg = str(info.value)
    g = 1e-3**-0.9
    assert f"{g:.4g}" in msg  # the operator gain
    assert f"{1e-3 * 60 * g:.3g}" in msg  # the per-step factor
    assert "w_h <=" in msg and "rad/s" in msg and "allow_unstable=True" in msg


def test_gl_method1_override_really_diverges(two_link):
    """With the override, method 1 on GL at h = 1e-3 diverges (within 50 ms) and keeps the partial run."""
    with pytest.warns(StabilityOverrideWarning):
        c = method1(two_link, 1e-3, scheme="gl", allow_unstable=True)
    with pytest.raises(fnftsm.errors.SimulationDiverged) as info:
        paper_run(two_link, c, duration=1.0)
    err = info.value
    assert err.time < 0.05
    assert err.result is not None and err.result.metadata["status"] == "diverged"
    assert err.result.t[-1] == pytest.approx(err.time)
    assert len(err.result) >= 2 and np.all(np.isfinite(err.result.q[0]))


def test_band_limited_default_passes_and_wide_band_fails(two_link):
    """At 1 kHz the default band is stable (factor <= 1); a 100 rad/s corner is refused (it diverges)."""
    c = method1(two_link, 1e-3)
    # the band is chosen for dt a w_h^0.9 = 1; the first-order-hold operator weighs u_n slightly less than w_h^0.9
    assert 0.95 < c.per_step_factor() <= 1.0
    with pytest.raises(fnftsm.errors.StabilityError):
        method1(two_link, 1e-3, band=(1e-3, 100.0))


def test_ctc_stability_check(two_link):
    """Computed torque with dt * kd >= 2 is refused."""
    with pytest.raises(fnftsm.errors.StabilityError, match=r"dt \* gain"):
        ComputedTorque(two_link, 1e-2, kp=1e4, kd=250.0)


# ---------------------------------------------------------------- closed loop, paper case
@pytest.mark.parametrize(
    ("factory", "reach_max", "rmse_max"),
    [(method1, 0.6, 1e-3), (method2, 2.5, 4e-2), (method3, 1.0, 2e-3)],
)
@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_paper_methods_converge(two_link, factory, reach_max, rmse_max, mode):
    """Each method converges on the paper case; bounds are ~1.3x measured ones (sampled method 2 chatters more)."""
    ctrl = factory(two_link, 1e-3 if mode == "sampled" else None)
    r = paper_run(two_link, ctrl, mode=mode)
    assert np.all(first_reach_time(r, 0.01) < reach_max)
    assert np.all(rmse(r, 2.0) < rmse_max)


# ---------------------------------------------------------------- observer
def test_observer_converges_to_constant_disturbance(two_link):
    """The momentum observer's estimate converges to a constant disturbance (e^{-c t}, c = 50: 1e-6 by 0.5 s)."""
    c = ComputedTorque(two_link, 1e-3, observer=MomentumObserver(2, 50.0))
    r = simulate(two_link, c, PaperReference(), duration=1.0, disturbance=ConstantDisturbance(2, [5.0, -2.0]))
    late = r.t > 0.5
    # sampled data with state held over a period: O(h) bias from M0(q) v changing within the period
    np.testing.assert_allclose(r.tau_hat[late], np.broadcast_to([5.0, -2.0], r.tau_hat[late].shape), atol=2e-2)


def _fit(t, x, w):
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return np.hypot(a, b), np.arctan2(b, a)


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_observer_lag_matches_first_order(two_link, mode):
    """On 3 sin(2 pi t), tau_hat has the amplitude and phase of c / (s + c) at 2 pi rad/s within 5 %."""
    c_gain, w = 50.0, 2 * np.pi
    c = ComputedTorque(two_link, 1e-3 if mode == "sampled" else None, observer=MomentumObserver(2, c_gain))
    r = simulate(two_link, c, PaperReference(), duration=3.0, mode=mode, disturbance=SinusoidalDisturbance(2, 3, 1))
    h = c_gain / (1j * w + c_gain)
    late = r.t > 1.0
    for j in range(2):
        amp, ph = _fit(r.t[late], r.tau_hat[late, j], w)
        np.testing.assert_allclose(amp, 3 * abs(h), rtol=0.05)
        np.testing.assert_allclose(ph, np.angle(h), rtol=0.05)


def test_observer_uses_applied_torque(two_link):
    """Under saturation the observer sees the applied torque: with nominal = true plant it still estimates tau_d."""
    c = ComputedTorque(two_link, 1e-3, observer=MomentumObserver(2, 50.0))
    r = simulate(
        two_link,
        c,
        PaperReference(),
        duration=2.0,
        q0=[0.5, 0.0],
        disturbance=ConstantDisturbance(2, [3.0, 3.0]),
        torque_limit="urdf",
    )
    assert np.mean(r.tau != r.tau_cmd) > 0.01  # saturation happened
    np.testing.assert_allclose(r.tau_hat[r.t > 1.5], 3.0, atol=5e-2)


# ---------------------------------------------------------------- n joints
def _controllers(robot, dt):
    # the baselines get the same observer as the paper's methods: the comparison is about the feedback laws
    obs = lambda: MomentumObserver(robot.nv, 50.0)  # noqa: E731
    return [
        (method1(robot, dt), 3e-2),
        (method2(robot, dt), 0.25),
        (method3(robot, dt), 3e-2),
        (ComputedTorque(robot, dt, observer=obs()), 3e-2),
        (ComputedTorque(robot, dt, ki=2000.0, observer=obs()), 3e-2),
        (boundary_layer_smc(robot, dt, observer=obs()), 3e-2),
    ]


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_n_joint_tracking_under_perturbation(robot_name, ur5, panda):
    """UR5 and Panda track a smooth reference with every method and baseline under a payload and a disturbance.

    Plant: the nominal model plus a 1.5 kg payload at the last frame (half the Panda's rated 3 kg);
    disturbance: a 1 Hz sinusoid of 2 % of each joint's effort limit. Both reach the controllers'
    acceleration loops divided by M, which is small on the wrists, so the residual of the observer's
    first-order lag (8 % of the disturbance at 2 pi rad/s with c = 50) dominates. Measured max |e|
    after 1.5 s: methods 1 and 3 at 2e-3..4e-3 rad, the baselines 2e-3..2e-2 rad, so 3e-2 rad is the
    bound. Method 2 (eq. 32) reaches its surface at a rate scaled by lambda gamma |de|^(gamma - 1),
    which vanishes with the velocity error: it converges slowly and holds ~0.1 rad, bound 0.25 rad.
    """
    robot = {"ur5": ur5, "panda": panda}[robot_name]
    plant = fnftsm.perturb(robot, payload=fnftsm.Payload(robot.end_effector_frame(), 1.5))
    home = robot.coordinates(robot.random_configuration(np.random.default_rng(3))) * 0.5
    ref = SinusoidReference(home, amplitude=0.3, frequency=0.25)
    dist = SinusoidalDisturbance(robot.nv, 0.02 * robot.effort_limit, 1.0)
    for ctrl, tol in _controllers(robot, 1e-3):
        r = simulate(plant, ctrl, ref, duration=3.0, disturbance=dist)
        err = np.abs(r.e[r.t > 1.5]).max()
        assert err < tol, f"{ctrl.name} on {robot_name}: max |e| after 1.5 s = {err:.3g} rad (bound {tol})"


# ---------------------------------------------------------------- review additions
@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_inverse_inertia_observer_converges(two_link, mode):
    """L = c M0^-1: the estimate converges to a constant disturbance at the rate c / eig(M0) (slow on this arm)."""
    c = ComputedTorque(two_link, 1e-3 if mode == "sampled" else None, observer=InverseInertiaObserver(2, 50.0))
    r = simulate(
        two_link, c, PaperReference(), duration=6.0, mode=mode, disturbance=ConstantDisturbance(2, [5.0, -2.0])
    )
    # eig(M0) up to ~40 kg m^2: time constant up to ~0.8 s, so ~1e-3 relative after 6 s
    np.testing.assert_allclose(r.tau_hat[-1], [5.0, -2.0], atol=5e-2)


def test_inverse_inertia_observer_stable_on_light_joints(panda):
    """The sampled update is implicit: stable on the Panda at 1 kHz where explicit Euler diverges (h c / eig ~ 10)."""
    from fnftsm.reference import ConstantReference

    c = method1(panda, 1e-3, observer="inverse_inertia")
    r = simulate(panda, c, ConstantReference(np.zeros(7)), duration=1.0, disturbance=ConstantDisturbance(7, 0.5))
    np.testing.assert_allclose(r.tau_hat[-1], 0.5, atol=1e-3)


def test_inverse_inertia_observer_refuses_per_joint_gains():
    """Per-joint c breaks eq. (19) for L = c M0^-1 and is refused."""
    with pytest.raises(fnftsm.errors.ParameterError, match="must be one scalar"):
        InverseInertiaObserver(2, [200.0, 20.0])


def test_caputo_semantics_converge_slower(two_link):
    """Caputo operators (no RL kick) leave |e1| ~ 0.017 rad at t = 4 s (docs/theory.md); RL is done by 0.5 s."""
    rl = paper_run(two_link, method1(two_link, None), mode="continuous", duration=4.0)
    caputo = paper_run(two_link, method1(two_link, None, semantics="caputo"), mode="continuous", duration=4.0)
    assert abs(rl.e[-1, 0]) < 1e-3
    assert 0.01 < abs(caputo.e[-1, 0]) < 0.03


def test_refined_default_band_is_stable(two_link):
    """With refined=True the default sampled band is shrunk until the per-step factor is 1 (not refused)."""
    c = method1(two_link, 1e-3, refined=True)
    assert c.per_step_factor() <= 1.0 + 1e-6
    assert c.operator_params["oustaloup_band_rad_s"][1] < 22.8


def test_unknown_and_conflicting_scheme_options(two_link):
    """Unknown operator options and options that duplicate method parameters are errors."""
    with pytest.raises(
        fnftsm.errors.ParameterError, match=r"unknown parameter\(s\) foo: not a parameter of .* k1, .*hold"
    ):
        method1(two_link, 1e-3, foo=1)
    with pytest.raises(fnftsm.errors.ParameterError, match="use oustaloup_order="):
        method1(two_link, 1e-3, N=7)
    with pytest.raises(fnftsm.errors.ParameterError, match="configure sampled-data operators"):
        method1(two_link, None, hold="zoh")


def test_stability_message_for_accurate_schemes(two_link):
    """For GL the message says no practical period helps (g grows like dt^-(1-alpha))."""
    with pytest.raises(fnftsm.errors.StabilityError, match="no practical control period"):
        method1(two_link, 1e-3, scheme="gl")


# ---------------------------------------------------------------- compiled fast path
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"semantics": "caputo"}, {"paper_literal": True}, {"observer": "none"}, {"k3": 0.0, "c": [30.0, 80.0]}],
)
def test_fused_step_equals_composed_parts(two_link, kwargs):
    """The compiled step gives the composed parts' numbers (paper case, 1 s at 1 kHz, with saturation)."""
    fast = method1(two_link, 1e-3, **kwargs)
    slow = method1(two_link, 1e-3, fast=False, **kwargs)
    assert fast.path == "compiled" and slow.path == "composed"
    kw = dict(
        duration=1.0, q0=PAPER_Q0, v0=PAPER_V0, disturbance=SinusoidalDisturbance(2, 3.0, 1.0), torque_limit="urdf"
    )
    a = simulate(two_link, fast, PaperReference(), **kw)
    b = simulate(two_link, slow, PaperReference(), **kw)
    # same operations in the same order up to the summation order of two dot products
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.tau_hat, b.tau_hat, rtol=0, atol=1e-7)
    np.testing.assert_allclose(a.signals["bracket"], b.signals["bracket"], rtol=1e-9, atol=1e-9)


def test_fused_step_on_seven_joints(panda):
    """The compiled step and the parts agree on the Panda too (a 7-channel operator state)."""
    ref = SinusoidReference(np.zeros(7), 0.3, 0.25)
    dist = SinusoidalDisturbance(7, 0.5, 1.0)
    a = simulate(panda, method1(panda, 1e-3), ref, duration=0.5, disturbance=dist)
    b = simulate(panda, method1(panda, 1e-3, fast=False), ref, duration=0.5, disturbance=dist)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-10)

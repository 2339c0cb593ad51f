"""Plant integration (fnftsm.dynamics.integrator): RK4 as before, implicit friction for stiff URDFs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import fnftsm
from fnftsm import simulate
from fnftsm.control import ComputedTorque, method1
from fnftsm.disturbance import SinusoidalDisturbance
from fnftsm.dynamics.integrator import EXPLICIT_LIMIT, PlantIntegrator, _implicit_acceleration
from fnftsm.errors import ParameterError
from fnftsm.reference import PaperReference, SinusoidReference

DT = 1e-3


@pytest.fixture(scope="module")
def z1() -> fnftsm.RobotModel:
    """Unitree Z1: joint damping and Coulomb friction that are stiff against its link inertias."""
    return fnftsm.load_robot("z1", geometry=False)


def _numpy_rk4(robot, q, v, tau, d1, dm, d4, h):
    """The plant step as simulate() wrote it before the compiled stages (numpy RK4, friction-free ABA)."""
    m, data = robot.model, robot.model.createData()
    half, sixth = 0.5 * h, h / 6.0
    a1 = pin.aba(m, data, q, v, tau + d1).copy()
    q2, v2 = q + half * v, v + half * a1
    a2 = pin.aba(m, data, q2, v2, tau + dm).copy()
    q3, v3 = q + half * v2, v + half * a2
    a3 = pin.aba(m, data, q3, v3, tau + dm).copy()
    q4, v4 = q + h * v3, v + h * a3
    a4 = pin.aba(m, data, q4, v4, tau + d4).copy()
    return q + sixth * (v + 2.0 * (v2 + v3) + v4), v + sixth * (a1 + 2.0 * (a2 + a3) + a4)


def test_zero_friction_step_equals_numpy_rk4(two_link):
    """Without friction every logged step is the numpy RK4 step of the logged torque (to 1e-12, in practice exact)."""
    dist = SinusoidalDisturbance(2, 3.0, 1.0)
    res = simulate(
        two_link, method1(two_link, DT), PaperReference(), duration=0.3, q0=[0, 1], v0=[3, 0], disturbance=dist
    )
    assert res.metadata["integrator"] == "rk4"
    t = res.t
    for k in range(len(t) - 1):
        d1, dm, d4 = (np.asarray(dist(x, None, None), dtype=float) for x in (t[k], t[k] + DT / 2, t[k] + DT))
        q1, v1 = _numpy_rk4(two_link, res.q[k], res.v[k], res.tau[k], d1, dm, d4, DT)
        np.testing.assert_allclose(res.q[k + 1], q1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.v[k + 1], v1, rtol=0, atol=1e-12)


def test_auto_keeps_rk4_on_mild_damping_and_switches_on_stiff_friction(panda, z1):
    """'auto' keeps explicit RK4 on the Panda (h * rate ~ 0.02) and picks implicit friction on the Z1 (~350)."""
    mild = PlantIntegrator(panda, DT, 1)
    stiff = PlantIntegrator(z1, DT, 1)
    assert mild.scheme == "rk4" and mild.hs * mild.rate < EXPLICIT_LIMIT
    assert stiff.scheme == "rk4_implicit_friction" and stiff.hs * stiff.rate > 100


def test_implicit_stage_acceleration_solves_its_equation(z1, rng):
    """The implicit stage acceleration satisfies M a + b + F(v + h a) = u (residual at rounding level)."""
    q = z1.neutral()
    M = z1.mass_matrix(q)
    damping, coulomb, vc = z1.friction_parameters()
    fr = np.vstack([damping, coulomb])
    for _ in range(5):
        v = rng.normal(0.0, 2.0, z1.nv)
        u = rng.normal(0.0, 5.0, z1.nv)
        b = z1.nonlinear_effects(q, v)
        a = np.empty_like(v)
        _implicit_acceleration(M, b, v, u, DT, fr, vc, a)
        w = v + DT * a
        residual = M @ a + b + damping * w + coulomb * np.tanh(w / vc) - u
        np.testing.assert_allclose(residual, 0.0, atol=1e-9 * (np.max(np.abs(u)) + np.max(np.abs(b)) + 1.0))


def test_implicit_friction_holds_the_static_balance(z1):
    """A joint driven through stiff friction moves at the speed where friction balances the drive.

    The Z1's gripper joint (inertia 3e-4 kg m^2, damping 1 N m s/rad, Coulomb 1 N m) under a
    held 1.6 N m slides at v with F(v) = 1.6 N m, i.e. 0.6 rad/s (gravity off, other joints held
    by their own friction).
    """
    robot = z1.copy()
    robot.gravity_vector = [0.0, 0.0, 0.0]
    step = PlantIntegrator(robot, DT, 1, grid=(np.zeros((2002, 7)), np.zeros((2002, 7))))
    q, v = robot.neutral(), np.zeros(7)
    tau = np.zeros(7)
    tau[6] = 1.6
    for k in range(1000):
        q, v = step.step(q, v, tau, k * DT, k)
    np.testing.assert_allclose(v[6], 0.6, rtol=1e-6)


def test_implicit_friction_agrees_with_rk4_where_both_are_stable(panda):
    """On a mildly damped plant the split scheme and RK4 give the same run to the splitting error (1e-6 rad)."""
    ref = SinusoidReference(np.zeros(7), 0.3, 0.5)
    kw = dict(duration=0.5, disturbance=SinusoidalDisturbance(7, 0.5, 1.0))
    a = simulate(panda, method1(panda, DT), ref, integrator="rk4", **kw)
    b = simulate(panda, method1(panda, DT), ref, integrator="rk4_implicit_friction", **kw)
    assert b.metadata["integrator"] == "rk4_implicit_friction"
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-6)


@pytest.mark.parametrize("make", [lambda r: method1(r, DT), lambda r: ComputedTorque(r, DT)])
def test_stiff_friction_robot_runs_at_1khz(z1, make):
    """The Z1 at 1 kHz: explicit RK4 diverges within milliseconds, the implicit friction step runs and tracks."""
    ref = SinusoidReference(np.zeros(z1.nv), 0.2, 0.5)
    with pytest.raises(fnftsm.errors.SimulationDiverged):
        simulate(z1, make(z1), ref, duration=0.2, integrator="rk4")
    res = simulate(z1, make(z1), ref, duration=1.0)
    assert res.metadata["integrator"] == "rk4_implicit_friction"
    assert float(np.max(np.abs(res.e[500:]))) < 2e-2


def test_unknown_integrator_lists_the_valid_ones(two_link):
    """An unknown integrator name is a ParameterError naming the valid ones."""
    with pytest.raises(fnftsm.errors.ParameterError, match="rk4_implicit_friction"):
        simulate(two_link, method1(two_link, DT), PaperReference(), duration=0.01, integrator="euler")


def test_friction_compensation_on_by_default_and_recorded(z1, two_link):
    """Compensation is on for a URDF that declares friction, off for one that does not, and in the params."""
    assert ComputedTorque(z1, DT).params()["friction_compensation"] is True
    assert method1(z1, DT).params()["friction_compensation"] is True
    assert method1(two_link, DT).params()["friction_compensation"] is False
    assert ComputedTorque(z1, DT, friction_compensation=False).params()["friction_compensation"] is False


def test_known_friction_feedforward_improves_tracking(z1):
    """CTC-PD on the Z1 tracks 30x better with the URDF's friction compensated (at the reference velocity)."""
    ref = SinusoidReference(np.zeros(z1.nv), 0.2, 0.5)
    on = simulate(z1, ComputedTorque(z1, DT), ref, duration=1.0)
    off = simulate(z1, ComputedTorque(z1, DT, friction_compensation=False), ref, duration=1.0)
    rmse_on = np.sqrt(np.mean(on.e[500:] ** 2, axis=0))
    rmse_off = np.sqrt(np.mean(off.e[500:] ** 2, axis=0))
    assert np.max(rmse_on) < 2e-3
    assert np.max(rmse_off) > 30 * np.max(rmse_on)


def test_sampled_friction_compensation_is_the_documented_blend(z1):
    """The compensated torque request differs from the uncompensated one by the blend of Controller.known_terms.

    ``F0(v_ref) + beta (F0(v) - F0(v_ref)) + beta dt S (a_ref + u)``, S the secant slope of F0 from v to
    ``v_ref + dt a_ref``, computed here from the friction parameters (docs/simulation.md, "Known friction").
    """
    q, v = z1.neutral(), np.full(7, 0.05)
    ref = (q + 0.01, np.linspace(-0.5, 0.5, 7), np.linspace(1.0, -1.0, 7))
    a, b = ComputedTorque(z1, DT), ComputedTorque(z1, DT, friction_compensation=False)
    for c in (a, b):
        c.reset(0.0, q, v, ref)
    ta, tb = a.step(0.0, q, v, ref), b.step(0.0, q, v, ref)
    beta = a.friction_feedback
    damping, coulomb, vc = z1.friction_parameters()

    def f0(w):
        return damping * w + coulomb * np.tanh(w / vc)

    target = ref[1] + DT * ref[2]
    slope = (f0(target) - f0(v)) / (target - v)
    a_cmd = ref[2] + 400.0 * 0.01 + 40.0 * (ref[1] - v)
    expected = f0(ref[1]) + beta * (f0(v) - f0(ref[1])) + beta * DT * slope * a_cmd
    np.testing.assert_allclose(ta - tb, expected, rtol=1e-10, atol=1e-12)


def test_true_friction_can_differ_from_the_nominal(z1):
    """A plant with more friction than the nominal model still runs; the observer absorbs most of it.

    The arm joints stay within 1e-2 rad; the gripper joint (inertia 3e-4 kg m^2) is dominated by the
    0.2 N m of Coulomb friction the model does not know and is not checked here.
    """
    plant = fnftsm.perturb(z1, viscous=0.5, coulomb=0.2)
    ref = SinusoidReference(np.zeros(z1.nv), 0.2, 0.5)
    res = simulate(plant, method1(z1, DT), ref, duration=1.0)
    assert res.metadata["integrator"] == "rk4_implicit_friction"
    assert np.all(np.isfinite(res.e))
    assert float(np.max(np.abs(res.e[500:, :5]))) < 1e-2


def test_friction_feedback_is_a_factory_parameter_of_every_controller():
    """Every registered controller takes ``friction_feedback`` (beta of known_terms); outside [0, 1] is refused."""
    from fnftsm.control.registry import controller_names, get_controller

    robot = fnftsm.load_robot("z1", geometry=False)
    for name in controller_names():
        ctrl = get_controller(name).build(robot, 1e-3, friction_feedback=0.5)
        assert ctrl.friction_feedback == 0.5 and ctrl.describe()["params"]["friction_feedback"] == 0.5, name
        with pytest.raises(ParameterError, match=r"friction_feedback = 1.5 must lie in \[0, 1\]"):
            get_controller(name).build(robot, 1e-3, friction_feedback=1.5)
    # beta enters the law: the same state gives another torque with another beta
    a = get_controller("ctc_pd").build(robot, 1e-3, friction_feedback=0.0)
    b = get_controller("ctc_pd").build(robot, 1e-3)
    q, v = robot.neutral(), np.full(robot.nv, 0.3)
    ref = (robot.neutral(), np.zeros(robot.nv), np.zeros(robot.nv))
    for c in (a, b):
        c.reset(0.0, q, v, ref)
    assert not np.allclose(a.step(0.0, q, v, ref), b.step(0.0, q, v, ref))

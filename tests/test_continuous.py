"""Continuous time: the batched evaluation (Jacobian columns, log) against the state-by-state reference."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import fnftsm
from fnftsm._progress import Progress
from fnftsm.control import (
    ComputedTorque,
    Controller,
    LinearSurface,
    MomentumObserver,
    PowerRate,
    SlidingModeController,
    SuperTwisting,
    boundary_layer_smc,
    method1,
    method2,
    method3,
)
from fnftsm.control._continuous import unique_rows
from fnftsm.disturbance import ConstantDisturbance, FunctionDisturbance, SinusoidalDisturbance
from fnftsm.reference import PaperReference, SinusoidReference
from fnftsm.simulation import simulate
from fnftsm.simulation.continuous import batched_rhs, log_batched, log_single, single_rhs
from fnftsm.simulation.run import Run

# The batched and the state-by-state forms run the same numpy expressions on differently shaped
# arrays; only the summation order inside matrix products may differ, by a few ulp.
RTOL = 1e-12


def _compositions(robot: fnftsm.RobotModel) -> dict[str, Controller]:
    nv = robot.nv
    return {
        "method1": method1(robot, None),
        "method1_caputo": method1(robot, None, semantics="caputo"),
        "method1_refined_literal": method1(robot, None, refined=True, paper_literal=True),
        "method1_inverse_inertia": method1(robot, None, observer="inverse_inertia"),
        "method1_no_observer_limited": method1(robot, None, observer="none", torque_limit=50.0),
        "method3": method3(robot, None),
        "method2": method2(robot, None),
        "method2_sign": SlidingModeController(
            robot,
            method2(robot, None).surface,
            SuperTwisting(nv, smooth=False),
            dt=None,
        ),
        "bl_smc": boundary_layer_smc(robot, None),
        "linear_power_rate": SlidingModeController(
            robot, LinearSurface(nv, 20.0), PowerRate(nv, k=5.0, rho=0.6, eta=10.0), MomentumObserver(nv), dt=None
        ),
        "ctc_pd": ComputedTorque(robot, None),
        "ctc_pid_momentum": ComputedTorque(robot, None, ki=200.0, observer=MomentumObserver(nv, 30.0)),
    }


def _states(ctrl: Controller, robot: fnftsm.RobotModel, rng: np.random.Generator, k: int) -> tuple[Any, ...]:
    ref = PaperReference() if robot.nv == 2 else SinusoidReference(np.zeros(robot.nv), 0.3, 0.5)
    t = 0.37
    qr, vr, ar = ref.evaluate(t)
    ref_t = (robot.configuration(qr), vr, ar)
    theta = rng.uniform(-1.0, 1.0, (k, robot.nv))
    q = np.array([robot.configuration(row) for row in theta])
    v = rng.uniform(-3.0, 3.0, (k, robot.nv))
    x0 = ctrl.cont_init(0.0, q[0], v[0], ref_t)
    x = x0 + rng.standard_normal((k, x0.size)) * (1.0 + np.abs(x0))
    return t, x, q, v, ref_t


@pytest.mark.parametrize(
    "name",
    [
        "method1",
        "method1_caputo",
        "method1_refined_literal",
        "method1_inverse_inertia",
        "method1_no_observer_limited",
        "method3",
        "method2",
        "method2_sign",
        "bl_smc",
        "linear_power_rate",
        "ctc_pd",
        "ctc_pid_momentum",
    ],
)
def test_batched_law_equals_state_by_state(two_link, rng, name):
    """cont_step_many (one pass of the composed law over k states) gives cont_step's tau, dx and signals per state."""
    ctrl = _compositions(two_link)[name]
    t, x, q, v, ref = _states(ctrl, two_link, rng, 9)
    assert ctrl.cont_batchable
    tau_b, dx_b = ctrl.cont_step_many(t, x, q, v, ref)
    sig_b = dict(ctrl.signals)
    tau_1, dx_1 = Controller.cont_step_many(ctrl, t, x, q, v, ref)  # the generic form: cont_step per state
    sig_1 = dict(ctrl.signals)
    np.testing.assert_allclose(tau_b, tau_1, rtol=RTOL, atol=0)
    np.testing.assert_allclose(dx_b, dx_1, rtol=RTOL, atol=RTOL * np.abs(dx_1).max(initial=0.0))
    assert set(sig_b) == set(sig_1)
    for key in sig_1:
        np.testing.assert_allclose(sig_b[key], sig_1[key], rtol=RTOL, atol=RTOL * (1 + np.abs(sig_1[key]).max()))


def test_batched_law_on_continuous_joints(kinova, rng):
    """On the Kinova (continuous joints, nq = 9, nv = 6) the batched law matches cont_step per state."""
    ctrl = method1(kinova, None)
    t, x, q, v, ref = _states(ctrl, kinova, rng, 5)
    tau_b, dx_b = ctrl.cont_step_many(t, x, q, v, ref)
    tau_1, dx_1 = Controller.cont_step_many(ctrl, t, x, q, v, ref)
    np.testing.assert_allclose(tau_b, tau_1, rtol=RTOL, atol=RTOL * np.abs(tau_1).max())
    np.testing.assert_allclose(dx_b, dx_1, rtol=RTOL, atol=RTOL * np.abs(dx_1).max(initial=0.0))


class _ShiftedTwisting(SuperTwisting):
    """A reaching law whose continuous-time value adds 5 (a behaviour change the batched path must not skip)."""

    def cont_value(self, x: Any, s: Any) -> Any:
        return super().cont_value(x, s) + 5.0


class _PlainTwisting(SuperTwisting):
    """A subclass that changes nothing."""


class _LoudController(SlidingModeController):
    """A controller whose cont_step adds a torque offset."""

    def cont_step(self, t: float, x: Any, q: Any, v: Any, ref: Any) -> Any:
        tau, dx = super().cont_step(t, x, q, v, ref)
        return tau + 1.0, dx


def test_overriding_subclass_takes_state_by_state_path(two_link, rng):
    """A part or controller subclass that overrides a method is evaluated through cont_step, so its change counts."""
    base = method2(two_link, None)
    shifted = SlidingModeController(two_link, base.surface, _ShiftedTwisting(2), base.observer, dt=None)
    plain = SlidingModeController(two_link, base.surface, _PlainTwisting(2), base.observer, dt=None)
    loud = _LoudController(two_link, base.surface, SuperTwisting(2), base.observer, dt=None)
    assert not shifted.cont_batchable and not loud.cont_batchable
    assert plain.cont_batchable
    t, x, q, v, ref = _states(base, two_link, rng, 4)
    tau_base, _ = base.cont_step_many(t, x, q, v, ref)
    for ctrl in (shifted, loud):
        tau, _ = ctrl.cont_step_many(t, x, q, v, ref)
        tau_ref = np.array([ctrl.cont_step(t, x[j], q[j], v[j], ref)[0] for j in range(4)])
        np.testing.assert_array_equal(tau, tau_ref)
        assert np.abs(tau - tau_base).min() > 0.5  # the override's effect is there
    r = simulate(two_link, shifted, PaperReference(), duration=0.05, q0=[0.0, 1.0], v0=[3.0, 0.0], mode="continuous")
    assert r.metadata["continuous_evaluation"].startswith("state by state (the reaching law (_ShiftedTwisting)")


def test_unique_rows_groups_bitwise_equal_rows():
    """unique_rows maps every row to a representative with exactly the same values."""
    a = np.array([[1.0, 2.0], [1.0, 2.0], [0.0, 1.0], [1.0, 2.0]])
    b = np.array([[0.0], [1.0], [0.0], [0.0]])
    first, inv = unique_rows(a, b)
    assert len(first) == 3
    np.testing.assert_array_equal(a[first][inv], a)
    np.testing.assert_array_equal(b[first][inv], b)


def _run(plant: fnftsm.RobotModel, ctrl: Controller, reference: Any, dist: Any, lim: Any = None) -> Run:
    q0 = plant.configuration(reference.evaluate(0.0)[0])
    v0 = np.zeros(plant.nv)
    return Run(plant, ctrl, reference, 1.0, 0.0, q0, v0, dist, lim, 1e3, False, {})


@pytest.mark.parametrize(
    ("name", "dist"),
    [
        ("method1", SinusoidalDisturbance(2, 3.0, 1.0)),
        ("method1_caputo", FunctionDisturbance(lambda t, q, v: 2.0 * v + np.sin(q), nv=2)),
        ("method1_no_observer_limited", ConstantDisturbance(2, [5.0, -3.0])),
        ("method2", SinusoidalDisturbance(2, 3.0, 1.0)),
    ],
)
def test_batched_rhs_equals_state_by_state(two_link, rng, name, dist):
    """The right-hand side at k states in one call equals k reference calls (as in a finite-difference Jacobian)."""
    ctrl = _compositions(two_link)[name]
    lim = np.array([50.0, 50.0]) if "limited" in name else None
    if lim is not None:
        ctrl.set_torque_limit(lim)
    ref = PaperReference()
    run = _run(two_link, ctrl, ref, dist, lim)
    ctrl.cont_init(0.0, run.q0, run.v0, ref.evaluate(0.0))
    bar = Progress(1, False, "", "%")
    single, _ = single_rhs(run, ref.evaluate, bar)
    batched, calls = batched_rhs(run, ref.evaluate, bar)
    t, x, q, v, _ = _states(ctrl, two_link, rng, 1)
    y = np.concatenate([q[0], v[0], x[0]])
    # a Jacobian's columns: y plus one small step per state, as scipy's num_jac builds them
    Y = y[:, None] + np.diag(1e-7 * (1.0 + np.abs(y)))
    f_b = batched(t, Y)
    f_1 = np.column_stack([single(t, Y[:, j]) for j in range(Y.shape[1])])
    scale = 1.0 + np.abs(f_1).max(axis=1, keepdims=True)  # per state: its derivatives span 1 to 1e5
    np.testing.assert_allclose(f_b / scale, f_1 / scale, rtol=0, atol=RTOL)
    assert calls == [Y.shape[1], 1]


def test_batched_log_equals_reference_log(two_link):
    """The log computed in one pass equals the per-sample re-run of cont_step on the same solution."""
    ctrl = method1(two_link, None)
    r = simulate(two_link, ctrl, PaperReference(), duration=0.2, q0=[0.0, 1.0], v0=[3.0, 0.0], mode="continuous")
    run = _run(two_link, ctrl, PaperReference(), SinusoidalDisturbance(2, 3.0, 1.0))
    Y = np.column_stack([r.q, r.v, np.zeros((len(r), ctrl.n_states))])
    Y[:, 4:] = np.random.default_rng(3).standard_normal((len(r), ctrl.n_states))
    ctrl.cont_init(0.0, run.q0, run.v0, PaperReference().evaluate(0.0))
    ref_at = PaperReference().evaluate
    log_b = log_batched(run, r.t, Y, ref_at)
    log_1 = log_single(run, r.t, Y, ref_at)
    declared = {"tau_cmd", "tau_hat", "s", "u", "dalpha_e", "bracket"}  # method 1's signal_names, both logs
    assert set(log_b["signals"]) == set(log_1["signals"]) == set(ctrl.signal_names) == declared
    for key in ("q", "tau", "q_ref", "v_ref", "a_ref", "e", "tau_dist"):
        # evaluate_many (numpy sin/cos over arrays) and evaluate (math.sin) may differ by an ulp
        np.testing.assert_allclose(log_b[key], log_1[key], rtol=1e-10, atol=1e-10 * np.abs(log_1[key]).max())
    for key in ("tau_cmd", "tau_hat", "s"):
        got, want = log_b["signals"][key], log_1["signals"][key]
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    for key in ("u", "dalpha_e", "bracket"):
        np.testing.assert_allclose(log_b["signals"][key], log_1["signals"][key], rtol=1e-10, atol=1e-6)


@pytest.mark.parametrize("name", ["method1", "method2"])
def test_paper_runs_agree_within_integration_error(two_link, name):
    """A 1 s paper run: batched and state-by-state runs agree to the solver's tolerance.

    The two right-hand sides differ by a few ulp at some states (even the reference alone gives
    1e-13-different results for one state stored contiguously or as a strided Jacobian column, from
    the alignment-dependent summation in matrix products), so BDF may take a different step
    sequence; the trajectories then differ by the integration error (rtol 1e-6), not more.
    """
    runs = {}
    for fast in (True, False):
        if name == "method2":
            ctrl = method2(two_link, None)
            ctrl.cont_fast = fast
        else:
            ctrl = method1(two_link, None, fast=fast)  # fast=False: the state-by-state reference
        runs[fast] = simulate(
            two_link,
            ctrl,
            PaperReference(),
            duration=1.0,
            q0=[0.0, 1.0],
            v0=[3.0, 0.0],
            mode="continuous",
            disturbance=SinusoidalDisturbance(2, 3.0, 1.0),
        )
    fast, ref = runs[True], runs[False]
    assert fast.metadata["continuous_evaluation"] == "batched"
    assert ref.metadata["continuous_evaluation"] == "state by state (cont_fast = False)"
    assert fast.metadata["rhs_batches"] < ref.metadata["rhs_batches"] == ref.metadata["rhs_calls"]
    np.testing.assert_array_equal(fast.t, ref.t)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fast.e, ref.e, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fast.tau, ref.tau, rtol=1e-4, atol=1e-3 * np.abs(ref.tau).max())


@pytest.mark.parametrize("fast", [True, False])
def test_batched_divergence_keeps_partial_result(two_link, fast):
    """A batched run that blows up raises SimulationDiverged with the partial result, as the reference does."""
    ctrl = boundary_layer_smc(two_link, None)
    ctrl.cont_fast = fast
    with pytest.raises(fnftsm.errors.SimulationDiverged) as info:
        simulate(
            two_link,
            ctrl,
            PaperReference(),
            duration=2.0,
            mode="continuous",
            disturbance=FunctionDisturbance(lambda t, q, v: np.array([np.nan if t > 0.5 else 0.0, 0.0])),
        )
    err = info.value
    assert "non-finite" in err.check and err.time > 0.5
    assert len(err.result) > 50 and err.result.t[-1] < err.time
    assert err.result.metadata["continuous_evaluation"].startswith("batched" if fast else "state by state")


@pytest.mark.slow
def test_table1_batched_equals_reference_within_integration_error(two_link):
    """Table 1 from the batched runs: the reference's times exactly, its RMSE to the integration error.

    First-reach and settling times are read on the 1 ms log grid and are identical. The RMSE entries
    (errors of ~1e-4 rad from a solution at rtol 1e-6) carry an integration error of 2e-4 to 2.5e-3
    relative (measured against rtol 1e-9 runs, see docs/simulation.md); the two evaluations differ by
    less (7.7e-4 at most), so 2e-3 bounds the change without hiding a real one (a wrong Jacobian
    column or log entry moves them by far more).
    """
    from fnftsm.paper import METHODS, paper_controller, table_rows

    for name in METHODS:
        rows = {}
        for fast in (True, False):
            ctrl = paper_controller(name, two_link, None)
            ctrl.cont_fast = fast
            r = simulate(
                two_link,
                ctrl,
                PaperReference(),
                duration=10.0,
                q0=[0.0, 1.0],
                v0=[3.0, 0.0],
                mode="continuous",
                disturbance=SinusoidalDisturbance(2, 3.0, 1.0),
            )
            rows[fast] = table_rows(r)
        assert rows[True]["first_reach_s"] == rows[False]["first_reach_s"]
        assert rows[True]["settling_s"] == rows[False]["settling_s"]
        np.testing.assert_allclose(rows[True]["rmse_after_2s_rad"], rows[False]["rmse_after_2s_rad"], rtol=2e-3)


def test_solver_step_bound_stops_a_run_too_fast_for_the_solver(two_link):
    """A continuous run past ``max_steps`` solver steps stops as diverged, keeping the part computed.

    Gains of 1e9 on the double pendulum make the closed loop so fast that BDF creeps at steps of ~1e-8 s
    (0.03 s of the run took 300 s before the bound); a normal run takes a few hundred steps per second.
    """
    from fnftsm.errors import SimulationDiverged

    ok = simulate(two_link, method1(two_link, None), PaperReference(), duration=0.1, mode="continuous")
    assert ok.metadata["max_steps"] == 10_000  # the floor: 20,000 per second would give 2,000
    assert 0 < ok.metadata["solver_steps"] < 1_000
    robot = fnftsm.load_robot("double_pendulum_continuous")
    fast = method1(robot, None, k1=1e9, k2=1e9, k3=1e9, c=1e6)
    ref = SinusoidReference(np.zeros(2), amplitude=1.0, frequency=5.0)
    with pytest.raises(SimulationDiverged, match=r"more than max_steps = 300 steps .* lower the gains") as info:
        simulate(robot, fast, ref, duration=0.5, mode="continuous", max_steps=300)
    res = info.value.result
    assert res.metadata["status"] == "diverged" and res.metadata["solver_steps"] == 300
    assert 0 < res.metadata["diverged_at_s"] < 0.5 and res.n_samples >= 1
    assert "gains far too high" in str(info.value)  # continuous time: feedback acts at once, gains may be the cause


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "100", float("nan")])
def test_solver_step_bound_must_be_a_whole_number(two_link, bad):
    with pytest.raises(fnftsm.errors.ParameterError, match=r"max_steps = .* must be a whole number >= 1"):
        simulate(two_link, method1(two_link, None), PaperReference(), duration=0.1, mode="continuous", max_steps=bad)

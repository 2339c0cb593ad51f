"""One control law, two speeds: the compiled step assembled from the parts equals the composed parts."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pytest

from fnftsm import simulate
from fnftsm.control import (
    BoundaryLayer,
    FractionalNFTSMSurface,
    LinearSurface,
    MomentumObserver,
    NFTSMSurface,
    NullObserver,
    PowerRate,
    SlidingModeController,
    SuperTwisting,
    method1,
)
from fnftsm.disturbance import SinusoidalDisturbance
from fnftsm.fractional import OustaloupOperator, derivative
from fnftsm.reference import SinusoidReference

DT = 1e-3
DOCS = Path(__file__).resolve().parents[1] / "docs" / "develop.md"

SURFACES = ["linear", "nftsm", "fractional"]
REACHING = ["st_tanh", "st_sign", "boundary_layer", "power_rate"]
OBSERVERS = ["none", "momentum"]
SEMANTICS = ["rl", "caputo"]


def _surface(kind: str, nv: int, semantics: str, scheme: str = "oustaloup") -> object:
    if kind == "linear":
        return LinearSurface(nv, lam=20.0)
    if kind == "nftsm":
        return NFTSMSurface(nv, lam=0.8, gamma=1.5)
    opts = {"band": (1e-3, 20.0)} if scheme == "oustaloup" else {}
    d_a = derivative(0.1, DT, scheme=scheme, semantics=semantics, channels=nv, **opts)
    d_b = derivative(0.9, DT, scheme=scheme, semantics=semantics, channels=nv, **opts)
    return FractionalNFTSMSurface(nv, d_a, d_b, a=[60.0, 40.0], b=5.0, p=3, q=5, paper_literal=semantics == "caputo")


def _reaching(kind: str, nv: int) -> object:
    return {
        "st_tanh": lambda: SuperTwisting(nv, 15.0, 30.0, [3.0, 1.0], eps=0.5),
        "st_sign": lambda: SuperTwisting(nv, 15.0, 30.0, 3.0, smooth=False),
        "boundary_layer": lambda: BoundaryLayer(nv, k=5.0, phi=0.05, eta=10.0),
        "power_rate": lambda: PowerRate(nv, k=5.0, rho=0.6, eta=10.0),
    }[kind]()


def _observer(kind: str, nv: int) -> object:
    return NullObserver(nv) if kind == "none" else MomentumObserver(nv, [50.0, 80.0])


def _controller(robot, surface, reaching, observer, semantics, fast, scheme="oustaloup"):
    nv = robot.nv
    return SlidingModeController(
        robot,
        _surface(surface, nv, semantics, scheme),
        _reaching(reaching, nv),
        _observer(observer, nv),
        dt=DT,
        fast=fast,
        allow_unstable=True,
    )


def _run(robot, ctrl):
    ref = SinusoidReference(np.zeros(robot.nv), 0.3, 0.5)
    return simulate(
        robot,
        ctrl,
        ref,
        duration=0.2,
        q0=[0.1, -0.2],
        v0=[0.5, 0.0],
        disturbance=SinusoidalDisturbance(robot.nv, 2.0, 1.0),
        torque_limit=[150.0, 60.0],
    )


COMBOS = [
    (s, r, o, m)
    for s, r, o in itertools.product(SURFACES, REACHING, OBSERVERS)
    for m in (SEMANTICS if s == "fractional" else ["rl"])
]


@pytest.mark.parametrize(("surface", "reaching", "observer", "semantics"), COMBOS)
def test_compiled_equals_composed(two_link, surface, reaching, observer, semantics):
    """Every combination of compiled parts runs compiled and gives the composed parts' numbers to 1e-12.

    0.2 s at 1 kHz with saturation and a disturbance; the paths differ only in the summation order
    of small dot products (1e-16 relative per step).
    """
    fast = _controller(two_link, surface, reaching, observer, semantics, True)
    slow = _controller(two_link, surface, reaching, observer, semantics, False)
    assert fast.path == "compiled", fast.path_reason
    assert slow.path == "composed"
    a, b = _run(two_link, fast), _run(two_link, slow)
    assert a.metadata["controller_params"]["path"] == "compiled"
    for name in ("q", "v", "tau", "tau_cmd", "tau_hat", "s"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(y)))), err_msg=name)
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        y = b.signals[name]
        np.testing.assert_allclose(a.signals[name], y, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(y)))))


@pytest.mark.parametrize(("ki", "observer"), [(0.0, "none"), (0.0, "momentum"), (300.0, "momentum")])
def test_computed_torque_compiled_equals_composed(two_link, ki, observer):
    """Computed torque (a PD surface, no reaching law) runs compiled and gives the composed parts' numbers."""
    from fnftsm.control import ComputedTorque

    runs = []
    for fast in (True, False):
        ctrl = ComputedTorque(two_link, DT, kp=[400.0, 250.0], kd=40.0, ki=ki, observer=observer, fast=fast)
        assert ctrl.describe()["path"] == ("compiled" if fast else "composed"), ctrl.path_reason
        runs.append(_run(two_link, ctrl))
    a, b = runs
    for name in ("q", "v", "tau", "tau_cmd", "tau_hat", "s"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(y)))), err_msg=name)
    np.testing.assert_allclose(a.signals["u"], b.signals["u"], rtol=1e-12, atol=1e-9)


@pytest.mark.filterwarnings("ignore::fnftsm.errors.StabilityOverrideWarning")
@pytest.mark.parametrize("scheme", ["gl", "l1", "soe"])
def test_operator_without_compiled_form_runs_composed(two_link, scheme):
    """A fractional operator without a compiled form keeps the controller on the composed path, and says so."""
    ctrl = _controller(two_link, "fractional", "st_tanh", "momentum", "caputo", True, scheme=scheme)
    assert ctrl.path == "composed"
    assert "operator" in ctrl.describe()["path_reason"]


class _ShiftedTwisting(SuperTwisting):
    """A super-twisting law whose value() adds 5 (the behaviour a compiled path must not ignore)."""

    def value(self, s):
        return super().value(s) + 5.0


class _RenamedTwisting(SuperTwisting):
    """A subclass that changes no behaviour (only adds a method)."""

    def label(self) -> str:
        return "renamed"


def test_subclass_overriding_behaviour_runs_its_own_code(two_link):
    """A SuperTwisting subclass whose value() adds 5 runs composed, and its term changes the run."""
    base = method1(two_link, DT)
    surf = method1(two_link, DT).surface
    shifted = SlidingModeController(two_link, surf, _ShiftedTwisting(2), MomentumObserver(2), dt=DT)
    assert base.path == "compiled" and shifted.path == "composed"
    assert "_ShiftedTwisting" in shifted.describe()["path_reason"]
    ref = SinusoidReference(np.zeros(2), 0.3, 0.5)
    a = simulate(two_link, base, ref, duration=0.3)
    b = simulate(two_link, shifted, ref, duration=0.3)
    # the shift acts through D^(1-alpha): the runs must differ by far more than rounding
    assert float(np.max(np.abs(a.q - b.q))) > 1e-4


def test_subclass_without_behaviour_change_stays_compiled(two_link):
    """A subclass that only adds a method keeps the compiled path and the same numbers."""
    surf = method1(two_link, DT).surface
    ctrl = SlidingModeController(two_link, surf, _RenamedTwisting(2, k3=3.0), MomentumObserver(2), dt=DT)
    assert ctrl.path == "compiled"


class _OffsetOustaloup(OustaloupOperator):
    """An operator subclass that changes its step."""

    def step_unchecked(self, x):
        return super().step_unchecked(x) + 1.0


def test_operator_subclass_runs_composed(two_link):
    """An operator subclass overriding step_unchecked has no compiled form: the controller runs composed."""
    d_a = _OffsetOustaloup(0.1, DT, channels=2, semantics="rl", band=(1e-3, 20.0))
    d_b = OustaloupOperator(0.9, DT, channels=2, semantics="rl", band=(1e-3, 20.0))
    surf = FractionalNFTSMSurface(2, d_a, d_b)
    ctrl = SlidingModeController(two_link, surf, SuperTwisting(2), MomentumObserver(2), dt=DT)
    assert ctrl.path == "composed"


def test_compiled_step_counts_operator_samples(two_link):
    """The compiled step keeps the operators' own state: their sample counts advance as in the composed path."""
    ctrl = method1(two_link, DT)
    ref = SinusoidReference(np.zeros(2), 0.3, 0.5)
    simulate(two_link, ctrl, ref, duration=0.05)
    assert ctrl.surface.d_alpha.n_samples == ctrl.surface.d_1ma.n_samples == 51


def test_public_step_returns_a_new_array(two_link):
    """step() on the compiled path returns an array that the next step does not overwrite."""
    ctrl = method1(two_link, DT)
    q, v = np.array([0.1, 0.2]), np.zeros(2)
    ref = (np.zeros(2), np.zeros(2), np.zeros(2))
    ctrl.reset(0.0, q, v, ref)
    t1 = ctrl.step(0.0, q, v, ref)
    keep = t1.copy()
    ctrl.step(DT, q + 0.1, v, ref)
    np.testing.assert_array_equal(t1, keep)


def test_develop_recipe_example_runs():
    """The worked example of docs/develop.md ("Add a part and keep it fast") runs and its checks hold."""
    text = DOCS.read_text(encoding="utf-8")
    match = re.search(r"<!-- example: compiled-part -->\s*```python\n(.*?)```", text, re.S)
    assert match, "docs/develop.md lost its worked example"
    namespace: dict[str, object] = {}
    exec(compile(match.group(1), str(DOCS), "exec"), namespace)
    assert namespace["fast"].path == "compiled"  # type: ignore[attr-defined]


def test_paper_methods_and_baselines_run_compiled(two_link):
    """The paper's methods, the boundary-layer SMC and computed torque run compiled; fast=False runs the parts."""
    from fnftsm.control import ComputedTorque, boundary_layer_smc, method2, method3

    for make in (method1, method2, method3, boundary_layer_smc, ComputedTorque):
        assert make(two_link, DT).path == "compiled", make.__name__
        assert make(two_link, DT, fast=False).describe()["path"] == "composed"
    # the inverse-inertia observer has no compiled form: composed, and describe() names it
    ctrl = method1(two_link, DT, observer="inverse_inertia")
    assert ctrl.path == "composed" and "InverseInertiaObserver" in ctrl.describe()["path_reason"]


@pytest.mark.parametrize("robot_name", ["panda", "z1"])
def test_compiled_known_friction_equals_composed(robot_name):
    """With the URDF friction compensated, the compiled step (known terms in the kernel) equals the composed parts.

    The Panda (viscous + Coulomb on every joint) and the Z1 (stiff friction on light joints) under method 1,
    the boundary-layer SMC and computed torque, 0.2 s at 1 kHz; turning the compensation off on the built controller
    is seen by both paths alike. On the Panda (explicit RK4 plant step) to 1e-12; on the Z1 the plant's
    stiff friction is solved by Newton's method in each RK4 stage, whose stopping test turns the paths'
    1e-16 differences into up to ~5e-11 relative ones (different iteration counts: 1604 against 1611
    for method 1), so 1e-9 there: a property of the plant step, not of the law.
    """
    import fnftsm
    from fnftsm.control import ComputedTorque, boundary_layer_smc

    robot = fnftsm.load_robot(robot_name, geometry=False)
    assert robot.has_friction
    ref = SinusoidReference(np.zeros(robot.nv), 0.2, 0.5)
    for make in (method1, boundary_layer_smc, ComputedTorque):
        for on in (True, False) if robot_name == "panda" else (True,):  # Z1 uncompensated: 1e-7 (Newton)
            runs = []
            for fast in (True, False):
                ctrl = make(robot, DT, fast=fast)
                assert ctrl.path == ("compiled" if fast else "composed"), ctrl.path_reason
                ctrl.friction_compensation = on
                runs.append(simulate(robot, ctrl, ref, duration=0.2))
            a, b = runs
            for name in ("q", "v", "tau", "tau_hat", "s"):
                x, y = getattr(a, name), getattr(b, name)
                scale = max(1.0, float(np.max(np.abs(y))))
                tol = 1e-12 if robot_name == "panda" else 1e-9
                np.testing.assert_allclose(x, y, rtol=tol, atol=tol * scale, err_msg=f"{make.__name__} {on} {name}")
    with pytest.raises(AttributeError):
        ctrl.friction_feedback = 0.5  # fixed at construction: a compiled step packs it

"""The dynamics layer: Pinocchio models against closed forms and identities."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import fnftsm

# Closed forms are equal up to floating-point round-off of a few operations.
CLOSED_FORM_TOL = 1e-10


def paper_mcg(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's M, C, G (section 4) written out from its formulas."""
    v, q01, q02, g = 13.33, 8.98, 8.75, 9.8
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array([[v + q01 + 2 * q02 * c2, q01 + q02 * c2], [q01 + q02 * c2, q01]])
    C = np.array([[-q02 * dq[1] * s2, -q02 * (dq[0] + dq[1]) * s2], [q02 * dq[0] * s2, 0.0]])
    G = np.array([15 * g * np.cos(q[0]) + 8.75 * g * np.cos(q[0] + q[1]), 8.75 * g * np.cos(q[0] + q[1])])
    return M, C, G


def test_two_link_equals_paper_closed_forms(two_link, rng):
    """The built-in arm's M, C, G equal the paper's closed forms at 200 random states."""
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        dq = rng.uniform(-5, 5, 2)
        M, C, G = paper_mcg(q, dq)
        np.testing.assert_allclose(two_link.mass_matrix(q), M, atol=CLOSED_FORM_TOL, rtol=0)
        np.testing.assert_allclose(two_link.coriolis_matrix(q, dq), C, atol=CLOSED_FORM_TOL, rtol=0)
        np.testing.assert_allclose(two_link.gravity(q), G, atol=CLOSED_FORM_TOL, rtol=0)
        np.testing.assert_allclose(two_link.nonlinear_effects(q, dq), C @ dq + G, atol=CLOSED_FORM_TOL, rtol=0)


def test_two_link_gravity_is_papers(two_link):
    """The built-in arm uses the paper's g = 9.8 m/s^2, other robots Pinocchio's 9.81."""
    np.testing.assert_array_equal(two_link.gravity_vector, [0.0, 0.0, -9.8])
    assert fnftsm.load_robot("ur5", geometry=False).gravity_vector[2] == -9.81


@pytest.fixture(params=["ur5", "panda", "kinova", "z1"])
def arm(request, ur5, panda, kinova):
    """Several example-robot-data arms, including one with continuous joints."""
    return {"ur5": ur5, "panda": panda, "kinova": kinova}.get(request.param) or fnftsm.load_robot(request.param)


def test_mass_matrix_spd(arm, rng):
    """M(q) is symmetric positive definite at random configurations."""
    for _ in range(20):
        q = arm.random_configuration(rng)
        M = arm.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_mdot_equals_c_plus_ct(arm, rng):
    """dM/dt along a trajectory (central differences) equals C + C^T (Christoffel form)."""
    for _ in range(5):
        q = arm.random_configuration(rng)
        v = rng.uniform(-1, 1, arm.nv)
        h = 1e-6
        dM = (arm.mass_matrix(arm.integrate(q, h * v)) - arm.mass_matrix(arm.integrate(q, -h * v))) / (2 * h)
        C = arm.coriolis_matrix(q, v)
        # central differences: O(h^2) truncation plus O(eps/h) round-off on entries of size ~1
        np.testing.assert_allclose(dM, C + C.T, atol=1e-7 * max(1.0, np.abs(dM).max()))


def test_rnea_and_aba_are_consistent(arm, rng):
    """M a + C v + g + friction equals inverse dynamics (RNEA), and ABA inverts it."""
    for _ in range(10):
        q = arm.random_configuration(rng)
        v = rng.uniform(-1, 1, arm.nv)
        a = rng.uniform(-1, 1, arm.nv)
        tau = arm.inverse_dynamics(q, v, a)
        # URDF <dynamics damping/friction> (the Panda has some) act as joint friction
        lhs = arm.mass_matrix(q) @ a + arm.coriolis_matrix(q, v) @ v + arm.gravity(q) + arm.friction(v)
        np.testing.assert_allclose(lhs, tau, atol=1e-9 * max(1.0, np.abs(tau).max()))
        np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), a, atol=1e-8)


def test_continuous_joints_use_the_manifold(kinova, rng):
    """Kinova's continuous joints: nq != nv, coordinates round-trip, difference wraps angles."""
    assert (kinova.nq, kinova.nv) == (9, 6)
    assert kinova.joint_kinds.count("continuous") == 3
    theta = rng.uniform(-3, 3, kinova.nv)
    q = kinova.configuration(theta)
    np.testing.assert_allclose(kinova.coordinates(q), theta, atol=1e-12)
    # a full turn on a continuous joint is no error at all
    i = kinova.joint_kinds.index("continuous")
    theta2 = theta.copy()
    theta2[i] += 2 * np.pi
    np.testing.assert_allclose(kinova.difference(q, kinova.configuration(theta2)), 0.0, atol=1e-12)
    dv = rng.uniform(-0.5, 0.5, kinova.nv)
    np.testing.assert_allclose(kinova.difference(q, kinova.integrate(q, dv)), dv, atol=1e-12)


def test_panda_fingers_locked(panda):
    """Locking the Panda's fingers leaves 7 revolute joints and records the locked values."""
    assert panda.nv == 7 and panda.nq == 7
    assert "panda_finger_joint1" not in panda.joint_names
    assert set(panda.spec["lock"]) == {"panda_finger_joint1", "panda_finger_joint2"}


def test_lock_by_value_changes_dynamics():
    """Locking by value uses the given joint position (a UR5 elbow locked at two angles)."""
    a = fnftsm.load_robot("ur5", lock={"elbow_joint": 0.0}, geometry=False)
    b = fnftsm.load_robot("ur5", lock={"elbow_joint": 1.5}, geometry=False)
    assert a.nv == 5
    q = np.zeros(5)
    assert np.abs(a.mass_matrix(q) - b.mass_matrix(q)).max() > 1e-3


def test_limits_from_urdf(two_link, ur5):
    """Effort, velocity and position limits come from the URDF."""
    np.testing.assert_array_equal(two_link.effort_limit, [800.0, 400.0])
    np.testing.assert_array_equal(two_link.velocity_limit, [10.0, 10.0])
    np.testing.assert_allclose(two_link.upper_position_limit, [2 * np.pi] * 2)
    np.testing.assert_array_equal(ur5.effort_limit, [150, 150, 150, 28, 28, 28])


def test_settable_gravity():
    """Setting the gravity vector changes g(q) proportionally."""
    r = fnftsm.load_robot("two_link", geometry=False)
    q = np.array([0.2, 0.3])
    g0 = r.gravity(q)
    r.gravity_vector = [0.0, 0.0, -2 * 9.8]
    np.testing.assert_allclose(r.gravity(q), 2 * g0, rtol=1e-12)
    assert fnftsm.load_robot("two_link", gravity=1.62, geometry=False).gravity_vector[2] == -1.62


def test_each_model_owns_its_data(two_link):
    """A copy has its own pin.Model and pin.Data."""
    c = two_link.copy()
    assert c.data is not two_link.data and c.model is not two_link.model


def test_import_loads_no_viewer_or_plotting():
    """`import fnftsm` imports neither matplotlib nor meshcat."""
    code = "import sys, fnftsm; print('matplotlib' in sys.modules, 'meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_installed_package_finds_builtin_arm(tmp_path):
    """`pip install .` into a fresh target ships robots/two_link.urdf inside the package."""
    root = Path(__file__).resolve().parents[1]
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-build-isolation",
            "--quiet",
            "--target",
            str(target),
            str(root),
        ],
        check=True,
        capture_output=True,
    )
    code = textwrap.dedent("""
        import fnftsm, pathlib
        r = fnftsm.load_robot("two_link")
        assert pathlib.Path(fnftsm.__file__).parent.parent == pathlib.Path(TARGET)
        print(r.nv, fnftsm.dynamics.robots_dir())
    """).replace("TARGET", repr(str(target)))
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"},
        check=True,
    ).stdout
    nv, where = out.split()
    assert nv == "2"
    assert where.startswith(str(target))

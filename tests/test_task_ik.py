"""Task-space IK (fnftsm.task.ik) and its joint reference: accuracy, refusal, cache, closed loop."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm.control.registry import get_controller
from fnftsm.errors import ParameterError, UnreachablePathError
from fnftsm.task import CirclePath, IKOptions, LissajousPath, SplineReference, clear_cache, solve_path
from fnftsm.task import ik as ik_module
from fnftsm.task.metrics import task_errors, task_summary

#: The IK's stated tolerance (IKOptions defaults) [mm], [deg].
TOL_MM, TOL_DEG = 0.1, 0.1


def _fk_error(robot: fnftsm.RobotModel, ref: object, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool position [mm] and orientation [deg] errors of the reference's configurations against the path."""
    q, _, _ = ref.evaluate_many(t)  # type: ignore[attr-defined]
    qs = np.array([robot.configuration(x) for x in q])
    pos, rot = robot.frame_placements(qs, ref.frame)  # type: ignore[attr-defined]
    err_p = np.linalg.norm(pos - ref.path.positions(t), axis=1) * 1e3  # type: ignore[attr-defined]
    m = np.einsum("nji,njk->nik", ref.path.rotations(t), rot)  # type: ignore[attr-defined]
    err_o = np.degrees(np.arccos(np.clip((np.trace(m, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    return err_p, err_o


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_reference_reproduces_a_circle_on_6_and_7_dof_arms(name: str, request: pytest.FixtureRequest) -> None:
    """The reference's forward kinematics follows a 0.1 m circle to the IK tolerance, on and between samples."""
    robot = request.getfixturevalue(name)
    ref = solve_path(robot, CirclePath(0.1, 2.0), duration=2.0, use_cache=False)
    assert ref.orientation_tracked
    t = np.linspace(0.0, 2.0, 997)  # off the 1 ms grid
    err_p, err_o = _fk_error(robot, ref, t)
    assert err_p.max() < TOL_MM, err_p.max()
    assert err_o.max() < TOL_DEG, err_o.max()
    assert ref.residual()["max_position_mm"] < TOL_MM
    q = np.array([robot.configuration(x) for x in ref.evaluate_many(t)[0]])
    lo, hi = robot.lower_position_limit, robot.upper_position_limit
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)  # inside the URDF limits
    assert np.all(np.abs(ref.evaluate_many(t)[1]) <= robot.velocity_limit * 1.01)


def test_planar_arm_follows_a_path_in_its_plane(two_link: fnftsm.RobotModel) -> None:
    """On the 2-DoF planar arm the 'auto' plane is its x-z plane; position-only IK follows a Lissajous figure there."""
    figure = LissajousPath((0.1, 0.05), (0.5, 1.0), center=[1.3, 0.0, 0.6])  # the start is away from home
    ref = solve_path(two_link, figure, duration=2.0, use_cache=False)
    assert not ref.orientation_tracked
    np.testing.assert_allclose(np.abs(ref.path.plane), [0.0, 1.0, 0.0], atol=1e-12)  # normal along y
    err_p, _ = _fk_error(two_link, ref, np.linspace(0.0, 2.0, 501))
    assert err_p.max() < TOL_MM, err_p.max()


def test_out_of_plane_path_on_planar_arm_is_refused(two_link: fnftsm.RobotModel) -> None:
    """A horizontal circle leaves the planar arm's plane: refused before the run, with the time and the distance."""
    with pytest.raises(UnreachablePathError, match=r"unreachable at t = .* s: .* missed by .* mm") as info:
        solve_path(two_link, CirclePath(0.1, 2.0, plane="xy"), duration=2.0, use_cache=False)
    assert 0.0 < info.value.time < 1.0 and info.value.distance_mm > TOL_MM


def test_unreachable_circle_is_refused_with_time_and_distance(ur5: fnftsm.RobotModel) -> None:
    """A 1 m circle around the UR5's tool leaves its workspace: refused naming the time, the target and the distance."""
    with pytest.raises(UnreachablePathError) as info:
        solve_path(ur5, CirclePath(1.0, 8.0, plane="xy"), duration=8.0, use_cache=False)
    err = info.value
    assert 0.0 < err.time < 8.0
    assert err.distance_mm > TOL_MM
    assert f"t = {err.time:.4g} s" in str(err) and "mm" in str(err) and "nothing was run" in str(err)
    assert err.orientation is not None and "quaternion (" in str(err)  # the whole target pose is named


def test_too_fast_circle_names_the_velocity_limit(ur5: fnftsm.RobotModel) -> None:
    """A circle faster than the joints allow is refused, naming the joint at its URDF velocity limit."""
    with pytest.raises(UnreachablePathError, match="velocity limit"):
        solve_path(ur5, CirclePath(0.3, 0.2, plane="xy"), duration=0.4, use_cache=False)


def test_unknown_frame_lists_the_frames(ur5: fnftsm.RobotModel) -> None:
    """A missing frame is refused with the robot's frames listed."""
    with pytest.raises(ParameterError, match=r"frame 'tool9' is not in robot .*tool0"):
        solve_path(ur5, CirclePath(0.1, 2.0), duration=1.0, frame="tool9")


def test_continuous_joints_are_unwrapped(kinova: fnftsm.RobotModel) -> None:
    """On the Kinova (three continuous joints, nq != nv) the reference is unwrapped and follows the path."""
    ref = solve_path(kinova, CirclePath(0.05, 1.0), duration=1.0, use_cache=False)
    assert ref.nv == kinova.nv == 6 and kinova.nq == 9
    err_p, err_o = _fk_error(kinova, ref, np.linspace(0.0, 1.0, 301))
    assert err_p.max() < TOL_MM and err_o.max() < TOL_DEG
    assert np.max(np.abs(np.diff(ref.samples, axis=0))) < 0.1  # no 2π jump between samples


def test_spline_derivatives_are_consistent() -> None:
    """SplineReference: v and a equal central finite differences of q and v; it interpolates its samples."""
    rng = np.random.default_rng(42)
    h = 1e-2
    t = h * np.arange(101)
    samples = np.column_stack([np.sin(2 * t), np.cos(3 * t) + 0.01 * rng.standard_normal(t.size)])
    ref = SplineReference(0.0, h, samples)
    np.testing.assert_allclose(ref.evaluate_many(t)[0], samples, atol=1e-12)
    tt = np.linspace(0.05, 0.95, 77)
    d = 1e-6
    q1, v1, _ = ref.evaluate_many(tt + d)
    q0, v0, _ = ref.evaluate_many(tt - d)
    _, v, a = ref.evaluate_many(tt)
    np.testing.assert_allclose(v, (q1 - q0) / (2 * d), rtol=1e-5, atol=1e-5)  # O(d^2) truncation, rounding 1e-10/d
    np.testing.assert_allclose(a, (v1 - v0) / (2 * d), rtol=1e-4, atol=1e-3)
    for k in (0, 13, 76):  # the hot-path evaluate agrees with evaluate_many
        for x, y in zip(
            ref.evaluate(float(tt[k])), (ref.evaluate_many(tt[k : k + 1])[i][0] for i in range(3)), strict=True
        ):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)


def test_cache_returns_the_same_reference_and_is_bounded(
    two_link: fnftsm.RobotModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same inputs hit the in-process cache; it keeps at most CACHE_ENTRIES references."""
    clear_cache()
    monkeypatch.setattr(ik_module, "CACHE_ENTRIES", 2)
    a = solve_path(two_link, CirclePath(0.05, 1.0), duration=0.5)
    assert solve_path(two_link, CirclePath(0.05, 1.0), duration=0.5) is a
    solve_path(two_link, CirclePath(0.05, 1.0), duration=0.6)
    solve_path(two_link, CirclePath(0.05, 1.0), duration=0.7)
    assert len(ik_module.CACHE) == 2
    assert solve_path(two_link, CirclePath(0.05, 1.0), duration=0.5) is not a  # evicted, recomputed
    with pytest.raises(ParameterError, match="over the bound"):
        solve_path(two_link, CirclePath(0.05, 1.0), duration=1e4, options=IKOptions(dt=1e-3))
    clear_cache()


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_perfect_model_run_tracks_the_path(mode: str, ur5: fnftsm.RobotModel, two_link: fnftsm.RobotModel) -> None:
    """Nominal = true, no noise: computed torque keeps the tool within 0.05 mm after 1 s (UR5, 2-link)."""
    robot = ur5 if mode == "sampled" else two_link
    dt = 1e-3 if mode == "sampled" else None
    ref = solve_path(robot, CirclePath(0.1, 2.0), duration=2.0)
    ctrl = get_controller("ctc_pd").build(robot, dt)
    res = fnftsm.simulate(robot.copy(), ctrl, ref, duration=2.0, mode=mode)
    out = task_summary(res, robot, t0=1.0)
    # Measured: 3e-3 mm (UR5, sampled) -- the bound leaves a 10x margin for the 1 kHz sampling.
    assert out["task_rmse_after_1s_mm"] < 0.05, out
    assert out["task_max_after_1s_mm"] < 0.1, out
    err_p, _ = task_errors(res, robot)
    assert err_p.shape == res.t.shape


def test_orientation_from_samples_is_followed(ur5: fnftsm.RobotModel) -> None:
    """A sampled path with quaternions (a 0.3 rad turn of the tool about z while it moves 5 cm) is followed in pose."""
    from fnftsm.task import SampledPath
    from fnftsm.task.ik import task_home
    from fnftsm.task.paths import rotation_from_quaternion, rotation_to_quaternion

    home = ur5.configuration(task_home(ur5, "tool0"))
    pos, rot = ur5.frame_placements(home[None, :], "tool0")
    t = np.linspace(0.0, 2.0, 21)
    turn = 0.3 * (1 - np.cos(np.pi * t / 2.0)) / 2  # [rad], at rest at both ends
    rz = np.array([[[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]] for a in turn])
    quat = rotation_to_quaternion(rz @ rot[0])
    positions = pos[0] + np.outer(turn / 0.3, [0.0, 0.05, 0.0])
    ref = solve_path(ur5, SampledPath(t, positions, quat), duration=2.0, use_cache=False)
    err_p, err_o = _fk_error(ur5, ref, np.linspace(0.0, 2.0, 301))
    assert err_p.max() < TOL_MM and err_o.max() < TOL_DEG
    np.testing.assert_allclose(ref.path.rotations([2.0])[0], rotation_from_quaternion(quat[-1]), atol=1e-9)

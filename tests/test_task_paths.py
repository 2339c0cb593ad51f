"""Tool paths (fnftsm.task.paths): geometry, anchoring, time laws, descriptions."""

from __future__ import annotations

import numpy as np
import pytest

from fnftsm.errors import ParameterError, ShapeError
from fnftsm.task import CirclePath, LinePath, LissajousPath, SampledPath, ToolPose, path_from_dict
from fnftsm.task.paths import plane_basis

HOME = ToolPose(np.array([0.5, 0.2, 0.3]), np.eye(3), (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])))
T = np.linspace(0.0, 8.0, 801)


def test_relative_circle_starts_at_home_and_keeps_its_radius() -> None:
    """An unanchored circle passes through home at t = 0, keeps its radius and plane; its centre is towards the base."""
    path = CirclePath(0.1, 4.0, plane="xy").anchored(HOME)
    p = path.positions(T)
    np.testing.assert_allclose(p[0], HOME.position, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p - path.center, axis=1), 0.1, atol=1e-12)
    np.testing.assert_allclose(p[:, 2], HOME.position[2], atol=1e-12)  # in the horizontal plane
    assert np.linalg.norm(path.center[:2]) < np.linalg.norm(HOME.position[:2])  # pulled towards the base
    np.testing.assert_allclose(p[400], p[0], atol=1e-12)  # one period: 4 s
    np.testing.assert_allclose(path.rotations(T[:3]), np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)


def test_arc_rests_at_both_ends() -> None:
    """An arc sweeps its angle in `period` seconds with the quintic law: at rest at both ends, then held."""
    path = CirclePath(
        0.2, 2.0, plane="xz", center=[0, 0, 0], start_angle=0.0, sweep=np.pi / 2, orientation=[0, 0, 0, 1]
    )
    p = path.positions([0.0, 1e-4, 2.0 - 1e-4, 2.0, 3.0])
    np.testing.assert_allclose(p[0], [0.2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(p[3], [0, 0, 0.2], atol=1e-12)
    np.testing.assert_allclose(p[4], p[3], atol=1e-12)
    assert np.linalg.norm(p[1] - p[0]) < 1e-9 and np.linalg.norm(p[2] - p[3]) < 1e-9  # zero speed at the ends


def test_any_plane_by_its_normal() -> None:
    """A normal vector gives an orthonormal in-plane basis perpendicular to it."""
    u, w = plane_basis([0.0, 1.0, 1.0])
    n = np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    np.testing.assert_allclose([u @ u, w @ w, u @ w, u @ n, w @ n], [1, 1, 0, 0, 0], atol=1e-12)
    with pytest.raises(ParameterError, match="unknown; valid: auto, xy"):
        CirclePath(0.1, 1.0, plane="ab")


def test_lissajous_and_line_pass_through_home() -> None:
    """A relative Lissajous figure and a relative line start at home; the line stops at its waypoints."""
    fig = LissajousPath((0.1, 0.05), (0.25, 0.5), (0.3, 0.0), plane="xy").anchored(HOME)
    np.testing.assert_allclose(fig.positions([0.0])[0], HOME.position, atol=1e-12)
    line = LinePath([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0]], [0.0, 1.0, 2.0], relative=True).anchored(HOME)
    p = line.positions([0.0, 1.0, 2.0, 5.0])
    np.testing.assert_allclose(p, HOME.position + np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0.1, 0.1, 0]]))
    h = 1e-5
    speed = np.linalg.norm(line.positions([1.0 + h])[0] - line.positions([1.0 - h])[0]) / (2 * h)
    assert speed < 1e-6  # at rest at a waypoint


def test_sampled_path_interpolates_positions_and_orientations() -> None:
    """A sampled path goes through its samples (positions and quaternions) and holds after the last."""
    t = np.linspace(0, 2, 9)
    pos = np.column_stack([0.4 + 0.1 * np.cos(t), 0.1 * np.sin(t), 0.3 + 0 * t])
    ang = 0.3 * t
    quat = np.column_stack([0 * t, 0 * t, np.sin(ang / 2), np.cos(ang / 2)])  # about z
    path = SampledPath(t, pos, quat)
    np.testing.assert_allclose(path.positions(t), pos, atol=1e-12)
    rz = path.rotations([1.0])[0]
    np.testing.assert_allclose(np.arctan2(rz[1, 0], rz[0, 0]), 0.3, atol=1e-9)
    np.testing.assert_allclose(path.positions([5.0])[0], pos[-1], atol=1e-12)
    with pytest.raises(ParameterError, match="norm"):
        SampledPath(t, pos, quat * 2)


@pytest.mark.parametrize(
    "path",
    [
        CirclePath(0.1, 4.0),
        CirclePath(0.1, 2.0, plane=[0, 1, 1], center=[0.4, 0, 0.3], sweep=1.0),
        LissajousPath(),
        LinePath([[0, 0, 0], [0.1, 0, 0]], [0.5, 1.5], relative=True),
        SampledPath([0, 1, 2], [[0.4, 0, 0.3], [0.4, 0.1, 0.3], [0.4, 0.1, 0.4]]),
    ],
)
def test_description_round_trip(path: object) -> None:
    """path_from_dict(to_dict()) rebuilds an equal path, before and after anchoring."""
    for p in (path, path.anchored(HOME)):  # type: ignore[attr-defined]
        again = path_from_dict(p.to_dict())
        assert again.to_dict() == p.to_dict()
        if again.absolute:
            np.testing.assert_allclose(again.positions(T), p.positions(T), atol=1e-12)


def test_bad_descriptions_name_the_rule() -> None:
    """Unknown types and arguments, and non-positive radii, are refused with the valid choices."""
    with pytest.raises(ParameterError, match="valid types: circle, lissajous, line, samples"):
        path_from_dict({"type": "spiral"})
    with pytest.raises(ParameterError, match=r"unknown circle path argument.*radus"):
        path_from_dict({"type": "circle", "radus": 0.1, "period": 1})
    with pytest.raises(ParameterError, match="radius = -1"):
        CirclePath(-1, 1.0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: CirclePath("a", 1.0), r"radius = 'a' must be a number \[m\]"),
        (lambda: CirclePath(0.1, 0.0), r"period = 0.0 \[s\] must be a positive finite number"),
        (lambda: CirclePath(0.1, 1.0, start_angle=float("nan")), r"start_angle = nan \[rad\] must be finite"),
        (lambda: CirclePath(0.1, 1.0, center=[1.0, 2.0]), r"center must have shape \(3,\).*three numbers x, y, z"),
        (lambda: LissajousPath(amplitude=(0.1, -1.0)), r"amplitude\[1\] = -1.0 \[m\] must be a positive"),
        (lambda: LissajousPath(phase=(0.0, "x")), r"phase\[1\] = 'x' must be a number \[rad\]"),
        (
            lambda: LinePath([[0, 0, 0], [1, 0, 0]], [1.0, 0.5]),
            r"times must start at >= 0 and increase strictly \(waypoint 1: t = 1 s, next 0.5 s\); sort the waypoints",
        ),
        (
            lambda: SampledPath([0.0, 1.0, 1.0], np.zeros((3, 3))),
            r"sample times must .* \(row 2: t = 1 s, next 1 s\); sort the rows and drop duplicates",
        ),
        (lambda: SampledPath([-1.0, 1.0], np.zeros((2, 3))), r"\(row 1: t = -1 s, next 1 s\)"),
        (lambda: SampledPath([0.0, float("nan")], np.zeros((2, 3))), "sample times hold NaN or inf"),
        (lambda: SampledPath([0.0, 1.0], [[0, 0, 0], [0, np.inf, 0]]), "holds NaN or inf"),
    ],
)
def test_bad_path_arguments_name_the_value_and_the_rule(make: object, match: str) -> None:
    """Each bad path argument is refused with its name, its value (a number, never a numpy repr) and the rule."""
    with pytest.raises((ParameterError, ShapeError), match=match) as info:
        make()  # type: ignore[operator]
    assert "np.float64" not in str(info.value)

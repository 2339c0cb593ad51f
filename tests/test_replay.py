"""Tests of fnftsm.replay: recording standalone HTML replays, live playback, the CLI glue.

The browser tests (marked ``browser``) open the replays in headless Chromium through Playwright
and inspect meshcat's three.js scene from JavaScript; one browser serves the whole module.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fnftsm
from fnftsm.cli._common import replay_option_help
from fnftsm.cli.replay import add_replay_arguments, run_replay
from fnftsm.dynamics import visual
from fnftsm.errors import FnftsmError, ParameterError
from fnftsm.replay import (
    RecordingWindow,
    ReplayGeometryWarning,
    ReplayScene,
    ReplaySizeWarning,
    ReplayWarning,
    play_live,
    record_replay,
)
from fnftsm.replay.resample import frame_count, frame_times, resample_configurations
from fnftsm.result import Result

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-quic",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
]
DOC_IMAGE = Path(__file__).resolve().parents[1] / "docs" / "img" / "replay_two_link.png"

# Keyframe values are stored as float32 in the file: 1e-6 m or rad is well above their rounding.
FLOAT32_TOL = 1e-6


# ----------------------------------------------------------------------------- helpers


def analytic_run(
    robot: fnftsm.RobotModel,
    *,
    duration: float = 2.0,
    dt: float = 0.01,
    lag: float = 0.3,
    amplitude: float = 0.8,
    controller: str = "method1",
    metadata: dict[str, Any] | None = None,
) -> Result:
    """A result whose joints follow sines, the simulated motion lagging the reference by ``lag`` [rad]."""
    t = np.arange(0.0, duration + dt / 2, dt)
    w = 2 * np.pi / duration * (1.0 + np.arange(robot.nv) / robot.nv)
    theta_ref = amplitude * np.sin(np.outer(t, w))
    theta = amplitude * np.sin(np.outer(t, w) - lag)
    q = np.array([robot.configuration(x) for x in theta])
    q_ref = np.array([robot.configuration(x) for x in theta_ref])
    md = {"robot_spec": robot.spec, "robot": robot.name, "controller": controller}
    md.update(metadata or {})
    return Result.from_arrays(t, q, np.gradient(theta, dt, axis=0), q_ref=q_ref, e=theta_ref - theta, metadata=md)


def recorded_info(path: Path) -> dict[str, Any]:
    """The JSON description a replay file carries."""
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="fnftsm-replay-info">(.*?)</script>', text, re.S)
    assert m is not None
    info: dict[str, Any] = json.loads(m.group(1))
    return info


def child_pids() -> set[int]:
    """Process ids whose parent is this process (read from /proc; Linux)."""
    me = os.getpid()
    out = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # Fields after the command name (which may contain spaces) start after the last ')'.
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[1]) == me and fields[0] != "Z":
            out.add(int(entry.name))
    return out


def pid_alive(pid: int) -> bool:
    """True when ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2 :].split()[0] != "Z"


@pytest.fixture(scope="module")
def two_link_run(two_link: fnftsm.RobotModel) -> Result:
    return analytic_run(two_link)


# ----------------------------------------------------------------------------- import and grid


def test_import_does_not_load_meshcat() -> None:
    """Importing fnftsm, fnftsm.replay and its CLI module loads neither meshcat nor matplotlib."""
    code = (
        "import sys, fnftsm, fnftsm.replay, fnftsm.cli.replay, fnftsm.dynamics.visual; "
        "print(any(m.split('.')[0] in ('meshcat', 'matplotlib') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_frame_grid_is_uniform_and_strictly_increasing() -> None:
    """10 s at 30 fps gives 301 frames 1/30 s apart, the last at 10 s; integer frames never repeat."""
    assert frame_count(10.0, 30) == 301
    assert frame_count(0.0, 30) == 1
    assert frame_count(1.0 / 3.0, 30) == 11  # 1/3 s · 30 = 10 up to rounding
    times = frame_times(2.0, 12.0, 30)
    assert times.size == 301
    np.testing.assert_allclose(np.diff(times), 1 / 30, rtol=1e-12)
    np.testing.assert_allclose(times[-1], 12.0, rtol=1e-12)
    assert frame_times(0.0, 1.05, 10)[-1] <= 1.05
    with pytest.raises(ParameterError, match="fps"):
        frame_count(1.0, 0.0)


def test_resample_matches_linear_motion(two_link: fnftsm.RobotModel) -> None:
    """Resampling a motion linear in time reproduces it exactly, and holds the ends outside the run."""
    t = np.linspace(0.0, 1.0, 7) ** 2  # non-uniform samples
    a, b = np.array([0.1, -0.4]), np.array([1.5, 2.0])
    q = a + np.outer(t, b)
    times = np.array([-0.5, 0.0, 0.123, 0.5, 0.999, 1.0, 3.0])
    got = resample_configurations(two_link, t, q, times)
    want = a + np.outer(np.clip(times, 0.0, 1.0), b)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_resample_on_the_manifold_for_continuous_joints(kinova: fnftsm.RobotModel) -> None:
    """With nq != nv (Kinova), resampling stays on the manifold and is exact for angles linear in time."""
    assert kinova.nq == 9 and kinova.nv == 6
    t = np.linspace(0.0, 1.0, 11)
    a, b = np.linspace(-1.0, 1.0, kinova.nv), np.linspace(0.5, 2.5, kinova.nv)  # < pi per sample step
    q = np.array([kinova.configuration(a + b * tt) for tt in t])
    times = frame_times(0.0, 1.0, 37.0)
    got = resample_configurations(kinova, t, q, times)
    want = np.array([kinova.configuration(a + b * tt) for tt in times])
    # Geodesic interpolation of (cos, sin) pairs is linear in the angle: exact up to rounding.
    np.testing.assert_allclose(got, want, atol=1e-12)
    for j in range(1, kinova.model.njoints):
        joint = kinova.model.joints[j]
        if joint.nq == 2:  # (cos, sin) of a continuous joint: unit norm
            norms = np.hypot(got[:, joint.idx_q], got[:, joint.idx_q + 1])
            np.testing.assert_allclose(norms, 1.0, atol=1e-12)
    # A smooth motion sampled every dt: piecewise-linear error <= dt²/8 · max|θ''| per coordinate.
    dt, amplitude, w = 1e-3, 2.5, np.linspace(1.0, 3.0, kinova.nv)
    t = np.arange(0.0, 1.0 + dt / 2, dt)
    q = np.array([kinova.configuration(amplitude * np.sin(w * tt)) for tt in t])
    got = resample_configurations(kinova, t, q, times)
    want = np.array([kinova.configuration(amplitude * np.sin(w * tt)) for tt in times])
    bound = dt**2 / 8 * amplitude * w.max() ** 2
    np.testing.assert_allclose(got, want, atol=1.01 * bound)


# ----------------------------------------------------------------------------- recording


def test_record_two_link_is_standalone_offline_html(tmp_path: Path, two_link_run: Result) -> None:
    """The file inlines meshcat's main.min.js, loads nothing from the network and describes the replay."""
    out = record_replay(two_link_run, tmp_path / "run")
    assert out == tmp_path / "run.html"
    text = out.read_text(encoding="utf-8")
    js = visual.import_meshcat().__file__
    main_js = (Path(js).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    assert main_js[:2000] in text and main_js[-2000:] in text
    assert not re.search(r"<script[^>]+src=", text), "no external script"
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", text))
    assert urls <= {"http://www.w3.org/1999/xhtml"}, f"network references: {sorted(urls)[:5]}"
    info = recorded_info(out)
    assert info["frames"] == frame_count(2.0, 30) == 61
    assert info["fps"] == 30
    np.testing.assert_allclose(info["duration"], 2.0)
    (entry,) = info["results"]
    assert entry["path"] == "/meshcat/two_link_method1"
    assert entry["geometry"] == "visual" and entry["reference"] == "ghost-visual"
    assert oct(out.stat().st_mode & 0o777) != "0o600", "not left private like a temporary file"


def test_recording_starts_no_server_or_process(
    tmp_path: Path, two_link_run: Result, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Recording works with process creation forbidden: no meshcat server, no subprocess, no stray child."""
    before = child_pids()

    def forbidden(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("recording must not start a process")

    monkeypatch.setattr(subprocess, "Popen", forbidden)
    record_replay(two_link_run, tmp_path / "a.html")
    monkeypatch.undo()
    assert child_pids() <= before


def test_static_html_of_the_recording_window(tmp_path: Path) -> None:
    """Meshcat's own API works on the recorder: Visualizer(window=RecordingWindow()).static_html()."""
    meshcat = visual.import_meshcat()
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    vis["box"].set_object(meshcat.geometry.Box([0.1, 0.2, 0.3]))
    vis["box"].set_transform(meshcat.transformations.translation_matrix([1.0, 0.0, 0.0]))
    page = vis.static_html()
    assert "MeshCat.Viewer" in page and "handle_command_bytearray" in page
    assert window.sent == 2
    with pytest.raises(FnftsmError, match="browser"):
        vis.get_image()  # would block forever on a real meshcat window without a browser


def test_root_delete_clears_the_animation_but_vis_delete_does_not(two_link: fnftsm.RobotModel) -> None:
    """Server semantics: the root-level animation survives vis.delete() and goes with vis['/'].delete()."""
    meshcat = visual.import_meshcat()
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = ReplayScene(analytic_run(two_link, duration=0.5))
    scene.load(vis)
    scene.animate(vis, 10)
    assert window.tree.animation is not None
    vis.delete()
    assert window.tree.animation is not None and "meshcat" not in window.tree
    vis["/"].delete()
    assert window.tree.animation is None


def _animation_command(window: RecordingWindow) -> dict[str, Any]:
    import umsgpack

    assert window.tree.animation is not None
    command: dict[str, Any] = umsgpack.unpackb(window.tree.animation)
    return command


def test_keyframes_are_strictly_increasing_integers_with_float_values(two_link: fnftsm.RobotModel) -> None:
    """Every track has keys at frames 0..M-1 exactly once; values are 3- or 4-float lists (float64 in)."""
    meshcat = visual.import_meshcat()
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = ReplayScene([analytic_run(two_link), analytic_run(two_link, controller="smc")])
    scene.load(vis)
    n = scene.animate(vis, 24)
    assert n == frame_count(2.0, 24)
    command = _animation_command(window)
    assert command["type"] == "set_animation" and command["options"]["play"] is True
    assert len(command["animations"]) == scene.animated_nodes > 0
    for anim in command["animations"]:
        assert anim["clip"]["fps"] == 24
        for track in anim["clip"]["tracks"]:
            frames = [k["time"] for k in track["keys"]]
            assert frames == list(range(n))
            width = {".position": 3, ".quaternion": 4}[track["name"]]
            assert all(len(k["value"]) == width for k in track["keys"])


def test_node_poses_match_the_closed_form_kinematics(two_link: fnftsm.RobotModel) -> None:
    """The stick figure's joint-2 sphere sits at (cos q1, 0, sin q1) m (link 1 is 1 m long, axis -y)."""
    q = np.array([[0.0, 0.0], [0.7, -0.2], [-1.3, 2.0]])
    geom = visual.stick_geometry(two_link)
    names = [o.name for o in geom.geometryObjects]
    pos, quat = visual.geometry_poses(two_link, geom, q)
    i = names.index("stick_joint_2")
    want = np.stack([np.cos(q[:, 0]), np.zeros(3), np.sin(q[:, 0])], axis=1)
    np.testing.assert_allclose(pos[:, i], want, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=2), 1.0, atol=1e-12)
    # The sampled animation holds the same poses (float32 in the file, float64 here).
    scene = ReplayScene(analytic_run(two_link, duration=1.0))
    meshcat = visual.import_meshcat()
    scene.load(meshcat.Visualizer(window=RecordingWindow()))
    times, nodes = scene.sample(10)
    tip = dict((p, x) for p, x, _, _ in nodes)["two_link_method1/robot/link2_2"]
    q_grid = resample_configurations(two_link, scene.entries[0].result.t, scene.entries[0].result.q, times)
    tool = np.array([two_link.frame_position(qq, "link2") for qq in q_grid])
    assert np.all(np.linalg.norm(tip - tool, axis=1) < 1.5), "the tip sphere is on link 2"


def test_several_robots_share_one_replay_side_by_side(
    tmp_path: Path, two_link: fnftsm.RobotModel, ur5: fnftsm.RobotModel
) -> None:
    """A UR5 run and a two-link run share one file, centred on x = 0, spacing apart along x only."""
    out = record_replay(
        [analytic_run(ur5, duration=1.0), analytic_run(two_link, duration=1.5, controller="smc")],
        tmp_path / "mixed.html",
        labels=["UR5 A", "UR5 A"],  # duplicate labels get distinct scene keys
        colors=["#ff0000", (0.0, 0.5, 1.0)],
    )
    info = recorded_info(out)
    keys = [r["key"] for r in info["results"]]
    assert keys == ["UR5_A", "UR5_A_2"]
    offsets = np.array([r["offset"] for r in info["results"]])
    spacing = 2.2 * max(visual.robot_reach(ur5), visual.robot_reach(two_link))
    np.testing.assert_allclose(offsets, [[-spacing / 2, 0, 0], [spacing / 2, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(info["duration"], 1.5)  # the longer run sets the clock
    assert [r["color"] for r in info["results"]] == ["#ff0000", "#0080ff"]
    # A recording draws the ghost from the robot's own (DAE) visual meshes, cloned and recoloured in the page.
    assert info["results"][0]["reference"] == "ghost-visual"


def test_kinova_with_continuous_joints_records(tmp_path: Path, kinova: fnftsm.RobotModel) -> None:
    """A Kinova run (nq = 9, nv = 6) records; its visual meshes, cloned and recoloured, are the ghost."""
    out = record_replay(analytic_run(kinova, duration=0.5), tmp_path / "kinova.html", fps=20)
    (entry,) = recorded_info(out)["results"]
    assert entry["geometry"] == "visual" and entry["reference"] == "ghost-visual"


def test_markers_style_and_no_reference(tmp_path: Path, two_link_run: Result) -> None:
    """The markers style draws one reference sphere; show_reference=False draws no reference at all."""
    meshcat = visual.import_meshcat()
    for style, want in (("markers", {"marker"}), (None, set())):
        window = RecordingWindow()
        vis = meshcat.Visualizer(window=window)
        scene = ReplayScene(two_link_run, reference_style=style or "ghost", show_reference=style is not None)
        scene.load(vis)
        node = window.tree["meshcat"]["two_link_method1"]
        assert set(node.get("reference", {})) == want
        assert ("trail" in node) == (style is not None)


# ----------------------------------------------------------------------------- bad input


def test_result_without_robot_spec_asks_for_robots(tmp_path: Path, two_link: fnftsm.RobotModel) -> None:
    """No metadata['robot_spec']: a ParameterError says to pass robots=; robots= then works."""
    run = analytic_run(two_link)
    bare = Result.from_arrays(run.t, run.q, run.v, q_ref=run.q_ref)
    with pytest.raises(ParameterError, match=r"robot_spec.*robots="):
        record_replay(bare, tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()
    assert record_replay(bare, tmp_path / "x.html", robots=two_link).exists()


def test_result_whose_spec_fails_asks_for_robots(tmp_path: Path, two_link_run: Result) -> None:
    """A spec naming no loadable robot: a ParameterError names the spec and says to pass robots=."""
    broken = Result.from_arrays(
        two_link_run.t, two_link_run.q, two_link_run.v, metadata={"robot_spec": {"robot": "nope"}}
    )
    with pytest.raises(ParameterError, match=r"cannot rebuild.*'nope'.*robots="):
        record_replay(broken, tmp_path / "x.html")


def test_non_finite_tail_is_cut_with_a_warning(tmp_path: Path, two_link_run: Result) -> None:
    """A run ending in NaN (diverged) replays up to its last finite sample; an all-NaN run is refused."""
    q = two_link_run.q.copy()
    q[150:] = np.nan
    diverged = Result.from_arrays(
        two_link_run.t, q, two_link_run.v, q_ref=two_link_run.q_ref, metadata=two_link_run.metadata
    )
    with pytest.warns(ReplayWarning, match="stops at t = 1.49"):
        out = record_replay(diverged, tmp_path / "d.html")
    np.testing.assert_allclose(recorded_info(out)["duration"], 1.49, rtol=1e-12)
    q[:] = np.nan
    nothing = Result.from_arrays(two_link_run.t, q, two_link_run.v, metadata=two_link_run.metadata)
    with pytest.raises(ParameterError, match="nothing to replay"):
        record_replay(nothing, tmp_path / "n.html")


def test_robot_of_the_wrong_size(tmp_path: Path, two_link_run: Result, ur5: fnftsm.RobotModel) -> None:
    """A robot whose nq differs from the result's is refused with both sizes in the message."""
    with pytest.raises(ParameterError, match=r"nq = 2.*nq = 6"):
        record_replay(two_link_run, tmp_path / "x.html", robots=[ur5])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fps": 0}, "fps"),
        ({"fps": float("nan")}, "fps"),
        ({"fps": True}, "fps"),
        ({"reference_style": "arrows"}, "ghost, markers"),
        ({"labels": ["a", "b"]}, "labels"),
        ({"colors": ["not-a-colour"]}, "colour"),
        ({"max_bytes": 10, "hard_max_bytes": 5}, "hard_max_bytes"),
        ({"spacing": -1.0}, "spacing"),
        ({"ee_frame": "no_such_frame"}, "frames are"),
    ],
)
def test_bad_arguments_are_refused(tmp_path: Path, two_link_run: Result, kwargs: dict[str, Any], match: str) -> None:
    """Each bad argument gets a ParameterError naming it; nothing is written."""
    with pytest.raises(ParameterError, match=match):
        record_replay(two_link_run, tmp_path / "x.html", **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_results_must_be_results(tmp_path: Path) -> None:
    """Paths, or an empty list, instead of Results get a ParameterError saying how to load runs."""
    with pytest.raises(ParameterError, match=r"Result\.load"):
        record_replay(["run.npz"], tmp_path / "x.html")  # type: ignore[list-item]
    with pytest.raises(ParameterError, match="empty"):
        record_replay([], tmp_path / "x.html")


MESH_URDF = """<?xml version="1.0"?>
<robot name="meshy">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="{mesh}"/></geometry></visual>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
  <link name="l2">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
</robot>
"""

TETRAHEDRON_STL = """solid tet
facet normal 0 0 -1
 outer loop
  vertex 0 0 0
  vertex 0.1 0 0
  vertex 0 0.1 0
 endloop
endfacet
facet normal 0 -1 0
 outer loop
  vertex 0 0 0
  vertex 0 0 0.1
  vertex 0.1 0 0
 endloop
endfacet
facet normal -1 0 0
 outer loop
  vertex 0 0 0
  vertex 0 0.1 0
  vertex 0 0 0.1
 endloop
endfacet
facet normal 1 1 1
 outer loop
  vertex 0.1 0 0
  vertex 0 0 0.1
  vertex 0 0.1 0
 endloop
endfacet
endsolid tet
"""


def test_missing_mesh_files_fall_back_to_a_stick_figure(tmp_path: Path) -> None:
    """A URDF whose mesh file is missing still replays, as a stick figure, with a ReplayGeometryWarning."""
    urdf = tmp_path / "meshy.urdf"
    urdf.write_text(MESH_URDF.format(mesh=str(tmp_path / "missing.stl")))
    robot = fnftsm.load_robot(urdf)
    assert robot.visual_model is None  # the loader could not read the mesh
    with pytest.warns(ReplayGeometryWarning, match="stick figure"):
        out = record_replay(analytic_run(robot, duration=0.5), tmp_path / "meshy.html")
    (entry,) = recorded_info(out)["results"]
    assert entry["geometry"] == "stick" and entry["reference"] == "ghost-stick"


def test_mesh_file_deleted_after_loading_uses_loaded_triangles(tmp_path: Path) -> None:
    """A mesh file removed after loading is drawn from the triangles Pinocchio loaded, without failing."""
    mesh = tmp_path / "tet.stl"
    mesh.write_text(TETRAHEDRON_STL)
    urdf = tmp_path / "meshy.urdf"
    urdf.write_text(MESH_URDF.format(mesh=str(mesh)))
    robot = fnftsm.load_robot(urdf)
    assert robot.visual_model is not None
    mesh.unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReplayGeometryWarning)
        out = record_replay(analytic_run(robot, duration=0.5), tmp_path / "meshy.html", robots=robot)
    (entry,) = recorded_info(out)["results"]
    assert entry["geometry"] == "visual"


def test_size_guard_decimates_past_the_soft_limit(tmp_path: Path, two_link_run: Result) -> None:
    """Past max_bytes the animation is decimated with a ReplaySizeWarning and the file fits the limit."""
    full = record_replay(two_link_run, tmp_path / "full.html", fps=120)
    limit = full.stat().st_size - 20_000
    with pytest.warns(ReplaySizeWarning, match=r"decimated to [0-9.]+ fps"):
        small = record_replay(two_link_run, tmp_path / "small.html", fps=120, max_bytes=limit)
    assert small.stat().st_size <= limit
    info = recorded_info(small)
    assert 1 < info["fps"] < 120 and info["frames"] < frame_count(2.0, 120)


def test_size_guard_refuses_past_the_hard_limit_and_leaves_nothing(tmp_path: Path, two_link_run: Result) -> None:
    """Past hard_max_bytes nothing is written: an existing file is kept and no temporary file is left."""
    out = tmp_path / "replay.html"
    out.write_text("previous replay")
    with pytest.raises(ParameterError, match=r"hard_max_bytes.*nothing was written.*force=True"):
        record_replay(two_link_run, out, max_bytes=100_000, hard_max_bytes=200_000)
    assert out.read_text() == "previous replay"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay.html"]
    with pytest.warns(ReplaySizeWarning, match="forced"):
        record_replay(two_link_run, out, max_bytes=100_000, hard_max_bytes=200_000, force=True)
    assert recorded_info(out)["fps"] == 30


def test_interrupted_write_leaves_no_partial_file(
    tmp_path: Path, two_link_run: Result, monkeypatch: pytest.MonkeyPatch
) -> None:
    """If the final rename fails, the temporary file is removed and nothing appears at the path."""

    def broken_replace(src: Any, dst: Any) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        record_replay(two_link_run, tmp_path / "sub" / "replay.html")
    assert list((tmp_path / "sub").iterdir()) == []


# ----------------------------------------------------------------------------- CLI


def _cli(argv: list[str]) -> tuple[int, str, str]:
    parser = add_replay_arguments(argparse.ArgumentParser(prog="fnftsm replay"))
    out, err = io.StringIO(), io.StringIO()
    code = run_replay(parser.parse_args(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def test_cli_records_saved_runs(tmp_path: Path, two_link: fnftsm.RobotModel) -> None:
    """`fnftsm replay A.npz B.npz --out r.html --fps 15` writes one replay of both runs and exits 0."""
    a = analytic_run(two_link).save(tmp_path / "a.npz")
    b = analytic_run(two_link, controller="smc").save(tmp_path / "b.npz")
    code, out, err = _cli([str(a), str(b), "--out", str(tmp_path / "r.html"), "--fps", "15"])
    assert code == 0, err
    assert "wrote" in out
    info = recorded_info(tmp_path / "r.html")
    assert info["fps"] == 15 and [r["controller"] for r in info["results"]] == ["method1", "smc"]
    code, _, _ = _cli([str(a), "--reference", "markers"])
    assert code == 0 and (tmp_path / "a.html").exists()  # default output next to the first run
    assert "--replay" not in replay_option_help() and "record_replay" in replay_option_help()


def test_cli_reports_bad_input_with_exit_code_2(tmp_path: Path, two_link: fnftsm.RobotModel) -> None:
    """A missing run file, or a run whose robot cannot be rebuilt, exits 2 with a message."""
    code, _, err = _cli([str(tmp_path / "missing.npz")])
    assert code == 2 and "no result file" in err
    run = analytic_run(two_link)
    bare = Result.from_arrays(run.t, run.q, run.v).save(tmp_path / "bare.npz")
    code, _, err = _cli([str(bare), "--out", str(tmp_path / "r.html")])
    assert code == 2 and "robots=" in err
    assert not (tmp_path / "r.html").exists()


# ----------------------------------------------------------------------------- live (no browser)


def test_live_server_is_shut_down_on_close_and_on_error(two_link_run: Result, monkeypatch: pytest.MonkeyPatch) -> None:
    """play_live's server process is gone after the with block, and also when loading the scene fails."""
    before = child_pids()
    with play_live(two_link_run, fps=10) as live:
        pid = live.server_pid
        assert pid is not None and pid_alive(pid)
        assert live.url.startswith("http://127.0.0.1:")
        assert live.stream(realtime=False) == frame_count(2.0, 10)
    assert not pid_alive(pid)

    def boom(self: Any, vis: Any) -> None:
        raise RuntimeError("scene failed")

    monkeypatch.setattr(ReplayScene, "load", boom)
    import fnftsm.replay.live as live_module

    started: list[int] = []
    real_start = live_module._start_server

    def spy(*args: Any, **kwargs: Any) -> Any:
        proc, zmq_url = real_start(*args, **kwargs)
        started.append(proc.pid)
        return proc, zmq_url

    monkeypatch.setattr(live_module, "_start_server", spy)
    with pytest.raises(RuntimeError, match="scene failed"):
        play_live(two_link_run)
    assert len(started) == 1, "a server was started before the failure"
    assert not pid_alive(started[0])
    assert child_pids() <= before


# ----------------------------------------------------------------------------- browser


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """One headless Chromium for the module; missing Chromium fails under CI and skips locally."""
    message = f"Chromium is not installed at {CHROMIUM}; .ci/run installs it (apt-get install -y chromium)"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:  # pragma: no cover - declared in the [test] extra
        message = "playwright is not installed (pip install -e '.[test]'); " + message
        sync_playwright = None
    if sync_playwright is None or not (Path(CHROMIUM).exists() or shutil.which("chromium")):
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    executable = CHROMIUM if Path(CHROMIUM).exists() else str(shutil.which("chromium"))
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class PageProbe:
    """A page with its JavaScript errors and its network requests recorded."""

    def __init__(self, browser: Any, *, offline: bool = True) -> None:
        self.page = browser.new_page(viewport={"width": 960, "height": 600})
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.bad_responses: list[str] = []
        self.page.on("pageerror", lambda exc: self.errors.append(f"pageerror: {exc}"))
        self.page.on("console", self._console)
        self.page.on("response", lambda r: self.bad_responses.append(r.url) if r.status >= 400 else None)
        if offline:
            self.page.route("**/*", self._route)

    def _console(self, msg: Any) -> None:
        if msg.type == "error":
            self.errors.append(f"console: {msg.text}")

    def _route(self, route: Any) -> None:
        url = route.request.url
        if url.startswith(("file:", "data:", "blob:")):
            route.continue_()
        else:
            self.requests.append(url)
            route.abort()

    def js_errors(self) -> list[str]:
        """Errors other than a missing favicon (the live server has none)."""
        favicon_only = all(u.endswith("/favicon.ico") for u in self.bad_responses)
        return [e for e in self.errors if not (favicon_only and "Failed to load resource" in e)]

    def scene(self) -> dict[str, Any]:
        """The robots under /meshcat (their parts and geometry names) and the animation clips."""
        info: dict[str, Any] = self.page.evaluate(
            """() => {
            const root = viewer.scene_tree.find(["meshcat"]);
            const out = {};
            for (const [key, node] of Object.entries(root.children)) {
                out[key] = {};
                for (const [part, child] of Object.entries(node.children)) {
                    out[key][part] = Object.keys(child.children).filter(k => k !== "<object>");
                }
            }
            const actions = viewer.animator.actions;
            return {
                nodes: out,
                duration: viewer.animator.duration,
                actions: actions.length,
                clip_durations: actions.map(a => a._clip.duration),
                track_lengths: actions.map(a => a._clip.tracks.map(t => t.times.length)),
                increasing: actions.every(a => a._clip.tracks.every(
                    t => t.times.every((x, i) => i === 0 || x > t.times[i - 1]))),
            };
        }"""
        )
        return info

    def show_time(self, t: float) -> None:
        """Pause the animation at time ``t`` [s] and wait until it is drawn."""
        self.page.evaluate(
            f"viewer.animator.pause(); viewer.animator.seek({t!r}); viewer.animator.display_progress({t!r});"
        )
        self.redraw()

    def redraw(self) -> None:
        """Render the scene as it is now and wait for two animation frames."""
        self.page.evaluate("viewer.set_dirty(); viewer.render();")
        self.page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")

    def screenshot(self) -> np.ndarray:
        """The page as an (H, W, 3) int16 array."""
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(self.page.screenshot())).convert("RGB"), dtype=np.int16)

    def projected_box(self, path: list[str]) -> list[float]:
        """Screen bounding box [x0, y0, x1, y1] in pixels of the scene node at ``path``."""
        box: list[float] = self.page.evaluate(
            """(path) => {
            const THREE = MeshCat.THREE;
            viewer.scene.updateMatrixWorld(true);
            const box = new THREE.Box3().setFromObject(viewer.scene_tree.find(path).object);
            const w = viewer.renderer.domElement.clientWidth, h = viewer.renderer.domElement.clientHeight;
            let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
            for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y])
                for (const z of [box.min.z, box.max.z]) {
                    const p = new THREE.Vector3(x, y, z).project(viewer.camera);
                    const px = (p.x + 1) / 2 * w, py = (1 - p.y) / 2 * h;
                    x0 = Math.min(x0, px); x1 = Math.max(x1, px); y0 = Math.min(y0, py); y1 = Math.max(y1, py);
                }
            return [x0, y0, x1, y1];
        }""",
            path,
        )
        return box

    def close(self) -> None:
        """Close the page."""
        self.page.close()


def _robot_is_visible(probe: PageProbe, key: str) -> tuple[np.ndarray, float, float]:
    """Screenshots with and without the robot; the differing pixels must lie where the robot projects."""
    shown = probe.screenshot()
    box = probe.projected_box(["meshcat", key, "robot"])
    probe.page.evaluate(f"viewer.scene_tree.find(['meshcat', {key!r}, 'robot']).object.visible = false;")
    probe.redraw()
    hidden = probe.screenshot()
    probe.page.evaluate(f"viewer.scene_tree.find(['meshcat', {key!r}, 'robot']).object.visible = true;")
    probe.redraw()
    diff = np.abs(shown - hidden).max(axis=2) > 24
    ys, xs = np.nonzero(diff)
    margin = 4
    inside = (xs >= box[0] - margin) & (xs <= box[2] + margin) & (ys >= box[1] - margin) & (ys <= box[3] + margin)
    return shown, float(diff.sum()), float(inside.mean()) if xs.size else 0.0


@pytest.mark.browser
def test_browser_two_link_replay(browser: Any, tmp_path: Path, two_link: fnftsm.RobotModel) -> None:
    """The two-link replay loads offline without JS errors, holds robot + ghost + trail, animates 3 s, shows the arm."""
    run = analytic_run(two_link, duration=3.0, lag=0.35)
    out = record_replay(run, tmp_path / "two_link.html", fps=30, labels=["two-link arm, method 1"])
    probe = PageProbe(browser)
    try:
        probe.page.goto(out.as_uri())
        scene = probe.scene()
        assert probe.js_errors() == [] and probe.requests == []
        key = "two-link_arm_method_1"
        assert set(scene["nodes"]) == {key}
        assert set(scene["nodes"][key]) == {"robot", "reference", "trail"}
        assert set(scene["nodes"][key]["robot"]) == {o.name for o in two_link.visual_model.geometryObjects}
        moving = sum(o.parentJoint != 0 for o in two_link.visual_model.geometryObjects)
        assert scene["actions"] == 2 * moving  # robot and ghost
        np.testing.assert_allclose(scene["duration"], 3.0, rtol=1e-6)
        np.testing.assert_allclose(scene["clip_durations"], 3.0, rtol=1e-6)
        assert all(lengths == [91, 91] for lengths in scene["track_lengths"]) and scene["increasing"]
        probe.show_time(1.2)
        _, changed, inside = _robot_is_visible(probe, key)
        assert changed > 300, "the robot covers pixels"
        assert inside > 0.95, "and they are where the robot projects"
        if os.environ.get("FNFTSM_WRITE_DOC_IMAGES") == "1":
            probe.page.set_viewport_size({"width": 1280, "height": 640})
            probe.page.evaluate("viewer.gui.open(); viewer.gui.__folders['Scene'].close();")
            probe.show_time(1.2)
            DOC_IMAGE.parent.mkdir(parents=True, exist_ok=True)
            probe.page.screenshot(path=str(DOC_IMAGE))
        assert probe.js_errors() == []
    finally:
        probe.close()


@pytest.mark.browser
def test_browser_three_controllers_and_a_ur5(
    browser: Any, tmp_path: Path, two_link: fnftsm.RobotModel, ur5: fnftsm.RobotModel
) -> None:
    """Three two-link controllers and a UR5 (DAE meshes) share one replay: four robots, one clock, no errors."""
    runs = [
        analytic_run(two_link, lag=lag, controller=name)
        for name, lag in (("method1", 0.1), ("method2", 0.3), ("smc", 0.6))
    ]
    runs.append(analytic_run(ur5, duration=1.5, controller="method1", metadata={"label": "UR5"}))
    out = record_replay(runs, tmp_path / "four.html", fps=20, reference_style="markers")
    probe = PageProbe(browser)
    try:
        probe.page.goto(out.as_uri())
        scene = probe.scene()
        assert probe.js_errors() == [] and probe.requests == []
        assert list(scene["nodes"]) == ["two_link_method1", "two_link_method2", "two_link_smc", "UR5"]
        assert set(scene["nodes"]["UR5"]["robot"]) == {o.name for o in ur5.visual_model.geometryObjects}
        assert all(node["reference"] == ["marker"] for node in scene["nodes"].values())
        np.testing.assert_allclose(scene["duration"], 2.0, rtol=1e-6)
        probe.show_time(0.7)
        _, changed, inside = _robot_is_visible(probe, "UR5")
        assert changed > 100 and inside > 0.95
    finally:
        probe.close()


@pytest.mark.browser
def test_browser_live_playback(browser: Any, two_link_run: Result) -> None:
    """A browser connected to play_live's server receives the scene and the animation; the server then stops."""
    probe = PageProbe(browser, offline=False)
    try:
        with play_live(two_link_run, fps=25) as live:
            pid = live.server_pid
            assert pid is not None
            probe.page.goto(live.url)
            probe.page.wait_for_function("viewer.animator.actions.length > 0", timeout=15_000)
            scene = probe.scene()
            assert list(scene["nodes"]) == ["two_link_method1"]
            assert set(scene["nodes"]["two_link_method1"]) == {"robot", "reference", "trail"}
            np.testing.assert_allclose(scene["duration"], 2.0, rtol=1e-6)
            assert scene["increasing"]
            probe.show_time(0.5)
            _, changed, inside = _robot_is_visible(probe, "two_link_method1")
            assert changed > 100 and inside > 0.95
            assert probe.js_errors() == []
        assert not pid_alive(pid)
    finally:
        probe.close()

"""Replays of tool-path runs: the target path and each run's tool trace as lines; each mesh written once."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fnftsm
from fnftsm.replay import record_replay
from fnftsm.task.metrics import task_path
from tests.test_replay import PageProbe, browser  # noqa: F401 - the browser fixture
from tests.test_task_integration import task_result

#: Float32 positions in the page: 1e-6 m is above their rounding at ~1 m.
FLOAT32_TOL = 1e-6


@pytest.mark.browser
def test_browser_draws_target_path_and_tool_traces(browser: Any, tmp_path: Path, two_link: fnftsm.RobotModel) -> None:  # noqa: F811
    """Two tool-path runs: each group holds a 'target' and a 'tool' line whose points are the path and the FK trace."""
    runs = [task_result(two_link, 2.0, 0.0, "exact"), task_result(two_link, 2.0, 0.2, "lagging")]
    out = record_replay(runs, tmp_path / "task.html", fps=20, labels=["exact", "lagging"])
    probe = PageProbe(browser)
    try:
        probe.page.goto(out.as_uri())
        assert probe.js_errors() == [] and probe.requests == []
        lines = probe.page.evaluate(
            """() => {
            const out = {};
            for (const key of ["exact", "lagging"]) for (const part of ["target", "tool"]) {
                const obj = viewer.scene_tree.find(["meshcat", key, part, "<object>"]).object;
                const pos = obj.geometry ? obj.geometry.attributes.position : null;
                out[key + "/" + part] = {type: obj.type, n: pos ? pos.count : 0, xyz: pos ? Array.from(pos.array) : []};
            }
            return out;
        }"""
        )
        path, frame, _ = task_path(runs[0])
        for key, run in zip(["exact", "lagging"], runs, strict=True):
            target, tool = lines[f"{key}/target"], lines[f"{key}/tool"]
            assert target["type"] == "Line" and tool["type"] == "Line" and target["n"] > 100 and tool["n"] > 100
            pts = np.asarray(target["xyz"]).reshape(-1, 3)
            np.testing.assert_allclose(pts[0], path.positions([0.0])[0], atol=FLOAT32_TOL)
            trace = np.asarray(tool["xyz"]).reshape(-1, 3)
            np.testing.assert_allclose(trace[-1], two_link.frame_placements(run.q[-1:], frame)[0][0], atol=FLOAT32_TOL)
        # The exact run's tool lies on its target; the lagging run's does not.
        exact_gap = np.abs(np.asarray(lines["exact/tool"]["xyz"]) - np.asarray(lines["exact/target"]["xyz"])).max()
        lag_gap = np.abs(np.asarray(lines["lagging/tool"]["xyz"]) - np.asarray(lines["lagging/target"]["xyz"])).max()
        assert exact_gap < 1e-4 < 1e-2 < lag_gap
        probe.show_time(1.0)
        assert probe.js_errors() == []
    finally:
        probe.close()


@pytest.mark.slow
def test_two_run_z1_replay_is_under_15_mb_with_each_mesh_once(tmp_path: Path) -> None:
    """A two-run, 10 s replay of the z1 (21 MB of DAE meshes) stays under 15 MB: each mesh is written once."""
    z1 = fnftsm.load_robot("z1")
    runs = [task_result(z1, 10.0, 0.0, "a"), task_result(z1, 10.0, 0.1, "b")]
    out = record_replay(runs, tmp_path / "z1.html", robots=[z1, z1], labels=["a", "b"])
    size = out.stat().st_size
    assert size < 15e6, f"{size / 1e6:.1f} MB"
    text = out.read_text(encoding="utf-8")
    clones = len(re.findall(r'\{"clone":', text))
    meshes = len(z1.visual_model.geometryObjects)
    assert clones == 3 * meshes  # robot b and both ghosts reuse robot a's meshes

"""The compiled control step loads from numba's on-disk cache in a new process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

_SCRIPT = """
import json, time
import fnftsm
from fnftsm.reference import PaperReference
robot = fnftsm.load_robot("two_link")
ctrl = fnftsm.method1(robot, 1e-3)
t = time.process_time()
fnftsm.simulate(robot, ctrl, PaperReference(), duration=0.01)
print(json.dumps({"cpu_s": time.process_time() - t, "path": ctrl.describe()["path"]}))
"""


def _run(cache: Path) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True, check=True)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.slow
def test_second_process_adds_no_cache_file_and_starts_faster(tmp_path):
    """A second process compiles nothing: no new .nbc file, and its first simulate costs far less CPU.

    The first process compiles the kernels (about 1.5 s of CPU); the second loads them (about 0.2 s).
    The ratio bound 0.6 is generous so that a loaded machine cannot make it fail.
    """
    first = _run(tmp_path)
    files_after_first = sorted(p.name for p in tmp_path.rglob("*.nbc"))
    assert files_after_first, "the first process should have written numba cache files"
    second = _run(tmp_path)
    files_after_second = sorted(p.name for p in tmp_path.rglob("*.nbc"))
    assert files_after_second == files_after_first
    assert second["path"] == "compiled"
    assert second["cpu_s"] < 0.6 * first["cpu_s"], (first, second)

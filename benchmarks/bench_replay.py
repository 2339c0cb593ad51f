"""Time and size of recording a 10 s UR5 replay at 30 fps, against the static scene alone.

Run: ``python benchmarks/bench_replay.py [--repeat 5] [--robot ur5] [--duration 10] [--fps 30]``.

Targets (issue 6): recording takes <= 2 s, and the file is at most the mesh payload plus 1 MB per
10 s per robot. The baseline is one ``static_html()`` of the same scene without animation
(geometry only), built in the same process, so the ratio shows what the animation adds.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import fnftsm
from fnftsm.dynamics import visual
from fnftsm.replay import RecordingWindow, ReplayScene, record_replay
from fnftsm.result import Result

MiB = 2**20


def analytic_run(robot: fnftsm.RobotModel, duration: float, dt: float = 1e-3) -> Result:
    """A run whose joints follow sines (1 kHz samples, like a simulation), lagging the reference."""
    t = np.arange(0.0, duration + dt / 2, dt)
    w = 2 * np.pi / duration * (1.0 + np.arange(robot.nv) / robot.nv)
    theta_ref = 0.8 * np.sin(np.outer(t, w))  # [rad]
    theta = 0.8 * np.sin(np.outer(t, w) - 0.2)  # [rad]
    q = np.array([robot.configuration(x) for x in theta])
    q_ref = np.array([robot.configuration(x) for x in theta_ref])
    return Result.from_arrays(
        t,
        q,
        np.gradient(theta, dt, axis=0),
        q_ref=q_ref,
        e=theta_ref - theta,
        metadata={"robot_spec": robot.spec, "robot": robot.name, "controller": "bench"},
    )


def static_scene_html(result: Result, robot: fnftsm.RobotModel) -> str:
    """The baseline: the same scene (robot, ghost, trail), no animation, rendered once."""
    meshcat = visual.import_meshcat()
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    ReplayScene(result, robots=robot).load(vis)
    html: str = vis.static_html()
    return html


def best_of(repeat: int, fn: object) -> tuple[float, float]:
    """Median and minimum wall time of ``repeat`` calls [s]."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--duration", type=float, default=10.0, help="replay length [s]")
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate [1/s]")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    robot = fnftsm.load_robot(args.robot)
    result = analytic_run(robot, args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "replay.html"
        base_med, base_min = best_of(args.repeat, lambda: static_scene_html(result, robot))
        rec_med, rec_min = best_of(args.repeat, lambda: record_replay(result, out, fps=args.fps, robots=robot))
        # Rebuilding the robot from metadata (robots=None) is what the CLI does; example-robot-data
        # models are cached per process, so this mostly measures URDF/mesh reloading on the first call.
        reb_med, _ = best_of(args.repeat, lambda: record_replay(result, out, fps=args.fps))
        size = out.stat().st_size
        # What the CLI does in a fresh process: load the saved run, rebuild the robot (meshes
        # included) from its metadata, record. Imports are excluded from the time.
        run = result.save(Path(tmp) / "run.npz")
        cold_code = (
            "import time, fnftsm.replay, fnftsm.result, meshcat; start = time.perf_counter(); "
            f"fnftsm.replay.record_replay(fnftsm.result.Result.load({str(run)!r}), {str(out)!r}, fps={args.fps!r}); "
            "print(time.perf_counter() - start)"
        )
        cold = float(
            subprocess.run([sys.executable, "-c", cold_code], capture_output=True, text=True, check=True).stdout
        )
    baseline_size = len(static_scene_html(result, robot).encode("utf-8"))
    animation = size - baseline_size
    budget = baseline_size + 1 * MiB * (args.duration / 10.0)  # one robot
    frames = int(np.floor(args.duration * args.fps + 1e-9)) + 1

    print(
        f"robot {args.robot}, {args.duration:g} s at {args.fps:g} fps ({frames} frames), N = {result.n_samples} samples"
    )
    print(
        f"static scene alone (baseline): median {base_med:.3f} s, min {base_min:.3f} s, {baseline_size / MiB:.2f} MiB"
    )
    print(f"record_replay(robots=robot):   median {rec_med:.3f} s, min {rec_min:.3f} s  (target <= 2 s)")
    print(f"record_replay(robots=None):    median {reb_med:.3f} s (robot rebuilt from metadata, cached)")
    print(f"fresh process, cold:           {cold:.3f} s (Result.load + rebuild with meshes + record)")
    print(f"ratio record / baseline:       {rec_med / base_med:.2f}")
    print(
        f"file size:                     {size / MiB:.2f} MiB = {baseline_size / MiB:.2f} MiB meshes + viewer "
        f"+ {animation / MiB:.3f} MiB animation (budget {budget / MiB:.2f} MiB)"
    )
    print("PASS" if rec_med <= 2.0 and size <= budget else "FAIL")


if __name__ == "__main__":
    main()

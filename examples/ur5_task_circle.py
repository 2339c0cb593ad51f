"""The UR5's tool draws a 0.1 m circle under the realistic scenario; prints the tool RMSE [mm] per controller."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fnftsm.dynamics import rebuild_robot
from fnftsm.scenarios import get_scenario
from fnftsm.studies.worker import build_case
from fnftsm.task.metrics import task_errors, task_summary

PATH = "circle:radius=0.1,period=4,plane=xy"  # 0.1 m [m], one turn per 4 s, horizontal


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--methods", default="method1,method3,bl_smc,ctc_pd")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--figure", type=Path, default=None, help="write the path seen from above and the error")
    args = parser.parse_args()
    scenario = get_scenario("realistic")
    runs = {}
    for method in args.methods.split(","):
        case = scenario.base_case(args.robot, method, path=PATH, duration=args.duration)
        plant, ctrl, ref, dist = build_case(case)
        result = case.simulate(plant, ctrl, ref, dist)
        m = task_summary(result, plant, case.metric_t0)
        runs[method] = (result, plant)
        print(
            f"{args.robot} {method:8s} tool RMSE after {case.metric_t0:g} s: {m['task_rmse_after_2s_mm']:.3g} mm, "
            f"max {m['task_max_after_2s_mm']:.3g} mm (IK residual {m['ik_residual_max_mm']:.2g} mm)"
        )
    if args.figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from fnftsm.task.metrics import task_path, tool_trace

        fig, (top, err) = plt.subplots(1, 2, figsize=(11, 4.5))
        first = next(iter(runs.values()))[0]
        path, frame, _ = task_path(first)
        target = path.positions(first.t)
        top.plot(target[:, 0], target[:, 1], "k--", lw=1, label="target path")
        for method, (result, plant) in runs.items():
            robot = rebuild_robot(result.metadata["robot_spec"], geometry=False)
            pos, _ = tool_trace(result, robot, frame)
            top.plot(pos[:, 0], pos[:, 1], lw=1, label=method)
            e, _ = task_errors(result, plant)
            err.semilogy(result.t, np.maximum(e * 1e3, 1e-4), lw=0.8, label=method)
        top.set(xlabel="x [m]", ylabel="y [m]", title=f"{args.robot} tool ({frame}) from above")
        top.set_aspect("equal", adjustable="datalim")
        err.set(xlabel="time [s]", ylabel="tool position error [mm]", title="realistic scenario")
        top.legend(fontsize=8)
        err.legend(fontsize=8)
        fig.tight_layout()
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=110)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()

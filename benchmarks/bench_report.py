"""Time and size of the paper case's HTML report, against the runs it reports on (same process).

Run: ``python benchmarks/bench_report.py [--repeat 3] [--duration 10] [--mode continuous] [--out DIR]
[--screenshot docs/img/report_paper.png]``.

Target (issue "standalone HTML experiment report"): the report of the paper case (three methods,
replays embedded) is written in at most 3 s beyond the runs themselves, and is at most 15 MiB. The
baseline is the paper case as ``examples/two_link.py --out DIR`` runs it (``python -m fnftsm
table1 --out DIR``: Table 1, the realistic table, and writing their files); the report is then
written from ``DIR`` as the example does (:func:`fnftsm.report.report_directory`), ``--repeat``
times. The replay alone (one
:func:`fnftsm.replay.record_replay` of the three runs) is timed too, to show where the time goes.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

MiB = 2**20


def screenshot(page: Path, image: Path, width: int = 1440, height: int = 1000) -> None:
    """Save the top of ``page`` as Chromium draws it (Debian's /usr/bin/chromium, through Playwright)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox", "--disable-gpu"])
        try:
            tab = browser.new_page(viewport={"width": width, "height": height})
            tab.goto(page.as_uri())
            image.parent.mkdir(parents=True, exist_ok=True)
            tab.screenshot(path=str(image))
        finally:
            browser.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3, help="reports written (median reported)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time of each run [s] (the paper's case: 10)")
    p.add_argument("--mode", choices=["continuous", "sampled"], default="continuous", help="simulation mode")
    p.add_argument("--out", type=Path, default=None, help="directory for the outputs (default: a temporary one)")
    p.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        help="also save the top of the report as seen by headless Chromium (docs/img/report_paper.png)",
    )
    args = p.parse_args()

    from fnftsm.cli import main as fnftsm_main
    from fnftsm.replay import record_replay
    from fnftsm.report import report_directory
    from fnftsm.result import Result

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out if args.out is not None else Path(tmp) / "paper"
        argv = ["table1", "--out", str(out), "--mode", args.mode, "--duration", str(args.duration), "--no-progress"]
        start, cpu = time.perf_counter(), time.process_time()
        with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
            fnftsm_main(argv)  # what examples/two_link.py --out DIR runs before writing its report
        t_runs, c_runs = time.perf_counter() - start, time.process_time() - cpu
        methods = ("method1", "method2", "method3")

        times, cpus = [], []
        for _ in range(args.repeat):
            start, cpu = time.perf_counter(), time.process_time()
            page = report_directory(out)
            times.append(time.perf_counter() - start)
            cpus.append(time.process_time() - cpu)
        size = page.stat().st_size
        if args.screenshot is not None:
            screenshot(page, args.screenshot)

        start = time.perf_counter()
        runs = [Result.load(out / f"{m}.npz") for m in methods]
        record_replay(runs, Path(tmp) / "replay_only.html", labels=list(methods))
        t_replay = time.perf_counter() - start

    t_report = statistics.median(times)
    summary = {
        "runs_s": round(t_runs, 3),
        "runs_cpu_s": round(c_runs, 3),
        "report_s_first": round(times[0], 3),
        "report_s_median": round(t_report, 3),
        "report_s_all": [round(t, 3) for t in times],
        "report_cpu_s_first": round(cpus[0], 3),
        "report_cpu_s_all": [round(t, 3) for t in cpus],
        "report_over_runs": round(t_report / t_runs, 4),
        "report_cpu_over_runs_cpu": round(statistics.median(cpus) / c_runs, 4),
        "replay_only_s": round(t_replay, 3),
        "report_over_replay_only": round(t_report / t_replay, 3),
        "report_MiB": round(size / MiB, 2),
        "duration_s": args.duration,
        "mode": args.mode,
    }
    print(json.dumps(summary, indent=1))
    print(
        f"report {t_report:.2f} s beyond the runs' {t_runs:.1f} s ({100 * t_report / t_runs:.1f} %; target <= 3 s; "
        f"CPU {cpus[0]:.2f} s the first time, {statistics.median(cpus):.2f} s median), "
        f"{size / MiB:.1f} MiB (target <= 15 MiB); the replay alone takes {t_replay:.2f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

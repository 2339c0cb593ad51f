"""``tune`` and ``compare`` as library calls: study, held-out evaluation, files.

:func:`tune` runs (or resumes) one study, evaluates the factory's default gains and the tuned ones on a
held-out set of cases whose seeds never appear in tuning, and writes ``best.json``, ``trials.csv`` and the
figures. :func:`compare` does that for every (robot, method) with the same budget and writes
``compare.json``, ``compare.md``, a tracking-against-chattering figure per robot and a replay per robot of
each method's median held-out run, side by side.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fnftsm._interrupts import STOP
from fnftsm._io import atomic_path, atomic_write, atomic_write_json, check_writable
from fnftsm.errors import ParameterError
from fnftsm.scenarios import Scenario, get_scenario
from fnftsm.studies.case import Case, jsonable
from fnftsm.tuning.evaluator import Evaluator
from fnftsm.tuning.outputs import trial_state, write_figures, write_trials_csv
from fnftsm.tuning.study import SCORE_FIELDS, Tuner, case_summary, storage_url

__all__ = ["compare", "tune"]


def tune(
    tuner: Tuner,
    trials: int,
    evaluator: Evaluator,
    out: str | Path,
    *,
    heldout: int = 8,
    progress: bool = False,
    figures: bool = True,
) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """Run the study to ``trials`` finished trials, evaluate held out, write ``best.json`` and ``trials.csv``.

    Args:
        tuner: the study's definition.
        trials: number of finished trials the study ends with (>= 1).
        evaluator: the executor the cases run on (entered).
        out: output directory.
        heldout: number of held-out cases (fresh plant and noise seeds).
        progress: show a progress bar (tqdm when installed).
        figures: write the figures (needs matplotlib).

    Returns:
        ``(best, records)``: the ``best.json`` content and the held-out records (``"default"``, ``"tuned"``).
    """
    if int(heldout) != heldout or heldout < 1:
        raise ParameterError(f"heldout = {heldout!r} must be a positive integer number of cases")
    out = check_writable(out)
    with STOP:  # SIGINT/SIGTERM stop at a check point, never inside a storage call or between the files
        return _tune(tuner, trials, evaluator, out, int(heldout), progress, figures)


def _tune(
    tuner: Tuner, trials: int, evaluator: Evaluator, out: Path, heldout: int, progress: bool, figures: bool
) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    start = time.perf_counter()
    study = tuner.optimize(trials, evaluator, progress=progress)
    best = tuner.best_trial(study)
    params = dict(best.user_attrs["params"])
    assert isinstance(tuner.scenario, Scenario)
    n_held = int(heldout) if (tuner.scenario.randomized or tuner.scenario.noisy) else 1
    defaults = tuner.spec.defaults(_nominal_for(tuner.robot), tuner.scenario.dt)
    default_score, default_records = tuner.evaluate({**defaults}, n_held, evaluator)
    tuned_score, tuned_records = tuner.evaluate(params, n_held, evaluator)
    all_trials = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    states = [trial_state(t) for t in all_trials]
    result = {
        "robot": tuner.robot,
        "method": tuner.method,
        "scenario": tuner.scenario.name,
        "params": jsonable(params),
        "tuning": {
            "trials": int(trials),
            "complete": states.count("complete"),
            "infeasible": states.count("infeasible"),
            "interrupted": states.count("interrupted"),
            "trials_with_divergence": sum(1 for t in all_trials if t.user_attrs.get("diverged")),
            "objective": tuner.objective,
            "constraints": list(tuner.constraints),
            "aggregate": tuner.aggregate,
            "cvar_level": tuner.cvar_level if tuner.aggregate == "cvar" else None,
            "plants": tuner.plants,
            "seed": tuner.seed,
            "storage": tuner.storage,
            "study_name": tuner.study_name,
            "best_trial": best.number,
            "values": dict(zip(tuner.objective_spec.value_names, best.values, strict=True)),
            "objectives": best.user_attrs.get("objectives", {}),
            "space_params": dict(best.params),
            "default_params": jsonable(defaults),
            "space": tuner.space.to_dict() if tuner.space is not None else None,
            "scenario": tuner.scenario.to_dict(),
            "executor": evaluator.description,
            "heldout_cases": n_held,
            "heldout_seeds": "numpy.random.SeedSequence(seed, spawn_key=(1, i)); tuning uses spawn_key=(0, i)",
            "wall_time_s": time.perf_counter() - start,
        },
        "heldout": {"default": default_score, "tuned": tuned_score},
    }
    STOP.check()  # a signal during the held-out runs: no file is written from an incomplete evaluation
    param_names = tuner.space.names if tuner.space is not None else []
    write_trials_csv(out / "trials.csv", all_trials, tuner.objective_spec, param_names)
    if figures:
        result["tuning"]["figures"] = write_figures(out, study, tuner.objective_spec)
    atomic_write_json(out / "best.json", result)
    return result, {"default": default_records, "tuned": tuned_records}


def _nominal_for(robot: str) -> Any:
    from fnftsm.tuning.study import _nominal

    return _nominal(robot)


def median_case(records: Sequence[Mapping[str, Any]], t0: float) -> Case | None:
    """The case of the median held-out run (by worst-joint RMSE; the lower median for an even count)."""
    ok = [(case_summary(r, t0)["rmse"], r) for r in records]
    ok = [(v, r) for v, r in ok if v is not None]
    if not ok:
        return None
    ok.sort(key=lambda x: x[0])
    return Case.from_dict(ok[(len(ok) - 1) // 2][1]["case"])


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, int):
        return str(x)
    return f"{x:.3g}"


def compare_markdown(table: Mapping[str, Any]) -> str:
    """``compare.md``: one table per robot, default and tuned gains of every method."""
    lines = [
        f"# Compare: scenario {table['scenario']}, {table['trials']} trials per (robot, method)",
        "",
        "Held-out cases (seeds never used in tuning); per case the worst joint, then the median (p95) over cases.",
    ]
    robots = list(dict.fromkeys(r["robot"] for r in table["rows"]))
    task = any(r.get("task_rmse_median_mm") is not None for r in table["rows"])  # a tool path was followed
    for robot in robots:
        lines += [
            "",
            f"## {robot}",
            "",
            "| method | gains | RMSE median [rad] | RMSE p95 [rad] | chattering [N m/s] | effort RMS [N m] "
            "| peak torque [N m] | saturated | diverged |" + (" tool RMSE median [mm] |" if task else ""),
            "|---|---|---|---|---|---|---|---|---|" + ("---|" if task else ""),
        ]
        for r in table["rows"]:
            if r["robot"] != robot:
                continue
            lines.append(
                f"| {r['method']} | {r['gains']} | {_fmt(r['rmse_median_rad'])} | {_fmt(r['rmse_p95_rad'])} | "
                f"{_fmt(r['chattering_median'])} | {_fmt(r['effort_rms_median'])} | {_fmt(r['peak_torque_median'])} "
                f"| {_fmt(r['saturation_median'])} | {r['diverged']}/{r['n']} |"
                + (f" {_fmt(r.get('task_rmse_median_mm'))} |" if task else "")
            )
    return "\n".join(lines) + "\n"


def _tradeoff_figure(path: Path, robot: str, rows: Sequence[Mapping[str, Any]]) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(6, 4.5))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for i, m in enumerate(methods):
        pts = {r["gains"]: r for r in rows if r["method"] == m}
        color = f"C{i}"
        xy = {g: (r["rmse_median_rad"], r["chattering_median"]) for g, r in pts.items()}
        for g, marker, fill in (("default", "o", "none"), ("tuned", "*", color)):
            if g in xy and None not in xy[g]:
                ax.scatter(*xy[g], marker=marker, s=90, facecolors=fill, edgecolors=color, label=f"{m} {g}")
        if all(g in xy and None not in xy[g] for g in ("default", "tuned")):
            ax.annotate("", xy=xy["tuned"], xytext=xy["default"], arrowprops={"arrowstyle": "->", "color": color})
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("held-out RMSE after t0, median [rad]")
    ax.set_ylabel("chattering, median [N m/s]")
    ax.set_title(f"{robot}: tracking against chattering (o default, * tuned)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return True


def compare(
    robots: Sequence[str],
    methods: Sequence[str],
    trials: int,
    out: str | Path,
    evaluator: Evaluator,
    *,
    scenario: str | Scenario = "realistic",
    objective: str = "rmse",
    aggregate: str = "mean",
    cvar_level: float = 0.75,
    plants: int = 3,
    heldout: int = 8,
    seed: int = 0,
    constraints: Sequence[str] = (),
    storage: str | None = None,
    progress: bool = False,
    replays: bool = True,
) -> dict[str, Any]:
    """Tune every (robot, method) with the same budget, evaluate held out, write the comparison.

    Each pair's study, ``best.json``, ``trials.csv`` and figures go to ``out/<robot>/<method>/``; the
    studies share one storage (default ``out/study.db``), so rerunning the command resumes where it stopped.

    Files: ``compare.json`` (rewritten after every pair, so an interrupted comparison keeps what finished),
    ``compare.md``, ``<robot>_tracking_vs_chattering.png`` and ``<robot>_median_runs.html``.

    Returns:
        The ``compare.json`` content: ``{"scenario", "trials", "rows": [{"robot", "method", "gains", ...S}]}``.
    """
    out = check_writable(out)
    scen = get_scenario(scenario)
    url = storage_url(storage, out)
    tuners = [
        Tuner(
            robot,
            method,
            scen,
            objective=objective,
            aggregate=aggregate,
            cvar_level=cvar_level,
            plants=plants,
            seed=seed,
            storage=url,
            constraints=tuple(constraints),
        )
        for robot in robots
        for method in methods
    ]  # every pair is checked before anything runs
    for robot in dict.fromkeys(robots):
        _nominal_for(robot)  # an unknown robot fails now, listing the valid names
    rows: list[dict[str, Any]] = []
    medians: dict[str, list[tuple[str, Case]]] = {}
    for tuner in tuners:
        best, records = tune(
            tuner, trials, evaluator, out / tuner.robot / tuner.method, heldout=heldout, progress=progress
        )
        for gains in ("default", "tuned"):
            score = best["heldout"][gains]
            rows.append(
                {"robot": tuner.robot, "method": tuner.method, "gains": gains, **{k: score[k] for k in SCORE_FIELDS}}
            )
        case = median_case(records["tuned"], scen.metric_t0)
        if case is not None:
            medians.setdefault(tuner.robot, []).append((tuner.method, case))
        table = {"scenario": scen.name, "trials": int(trials), "rows": rows}
        atomic_write_json(out / "compare.json", table)  # after every pair: a partial comparison is kept
    atomic_write(out / "compare.md", compare_markdown(table))
    for robot in dict.fromkeys(r["robot"] for r in rows):
        _tradeoff_figure(out / f"{robot}_tracking_vs_chattering.png", robot, [r for r in rows if r["robot"] == robot])
        if replays and medians.get(robot):
            _replay(out / f"{robot}_median_runs.html", medians[robot])
    return table


def _replay(path: Path, runs: Sequence[tuple[str, Case]]) -> str:
    """Re-run each method's median held-out case in this process and record them side by side."""
    from fnftsm.replay import record_replay
    from fnftsm.studies.worker import run_case

    results, labels = [], []
    for method, case in runs:
        rec = run_case(case, keep_result=True)
        results.append(rec["result"])
        labels.append(f"{method} (tuned, median held-out run)")
    return record_replay(results, path, labels=labels).name

"""The report's sections of studies (Monte Carlo and others), ``tune`` and ``compare`` directories."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from fnftsm.errors import FnftsmError
from fnftsm.figures import studies as SF
from fnftsm.figures.analysis import as_float, param_importances, parse_trials
from fnftsm.report.context import (
    _SCORE_FIELDS,
    _Context,
    _swatch,
    json_dumps,
    json_key,
    metric_label,
)
from fnftsm.report.page import Cell, Section, callout, esc, fmt, key_values, num, table, text
from fnftsm.report.sources import (
    CompareSource,
    StudySource,
    TuneSource,
)

# ----------------------------------------------------------------------------- studies

_STUDY_TABLE = (
    "rmse_after_{t0}s_rad",
    "chattering_Nm_per_s",
    "torque_rms_Nm",
    "torque_peak_Nm",
    "first_reach_s",
    "settling_s",
    "max_abs_error_rad",
    "observer_rmse_Nm",
    "saturation_fraction",
)


def _study_t0(studies: dict[str, dict[str, Any]]) -> str:
    t0s = {float(r["case"].get("metric_t0", 2.0)) for d in studies.values() for r in d["records"] if "case" in r}
    return f"{t0s.pop():g}" if len(t0s) == 1 else "2"


def _worst(values: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(values, axis=1) if values.size else np.empty(0)


def _study_section(ctx: _Context, src: StudySource) -> Section:
    from fnftsm.studies.study_result import metric_values

    kinds = sorted({d["kind"] for d in src.studies.values()})
    title = ("Monte Carlo study" if kinds == ["monte_carlo"] else "Study") + f": {src.path.name}"
    anchor = ctx.anchor(title)
    labels = list(src.studies)
    t0 = _study_t0(src.studies)
    files = {lab: str(src.files[lab]) for lab in labels}
    # overview
    rows = []
    for lab in labels:
        d, f = src.studies[lab], files[lab]
        agg = d["aggregate"]
        rows.append(
            [_swatch(ctx.color(lab), lab), text(d["kind"])]
            + [
                num(agg.get(k), f, json_key(["aggregate", k]))
                for k in ("n_runs", "n_complete", "n_diverged", "n_error")
            ]
            + [text(d.get("executor", "")), num(d.get("wall_time_s"), f, json_key(["wall_time_s"]))]
        )
    header = [
        "study",
        "kind",
        Cell("runs", cls="num"),
        Cell("complete", cls="num"),
        Cell("diverged", cls="num"),
        Cell("errors", cls="num"),
        "executor",
        Cell("wall time [s]", cls="num"),
    ]
    body = f"<p>From <code>{esc(src.path)}</code>.</p>" + table(header, rows)
    # statistics
    stat_header = [
        [text(""), text(""), text("")] + [Cell(_swatch(ctx.color(lab), lab).html, colspan=3) for lab in labels],
        [text("metric"), text("unit"), text("joint")]
        + [Cell(c, cls="num") for _ in labels for c in ("median", "5 %", "95 %")],
    ]
    stat_rows = []
    for template in _STUDY_TABLE:
        metric = template.format(t0=t0)
        entries = {lab: src.studies[lab]["aggregate"]["metrics"].get(metric) for lab in labels}
        if not any(entries.values()):
            continue
        label, unit = metric_label(metric)
        nv = max(len(e["n"]) for e in entries.values() if e)
        for j in range(nv):
            row: list[Cell | str] = [text(label, "key"), text(unit), text(j + 1)]
            for lab in labels:
                e = entries[lab]
                for stat in ("p50", "p5", "p95"):
                    v = e[stat][j] if e and j < len(e[stat]) else None
                    row.append(num(v, files[lab], json_key(["aggregate", "metrics", metric, stat, j])))
            stat_rows.append(row)
    body += table(stat_header, stat_rows, caption="Median and 5th–95th percentiles over the complete runs, per joint.")
    # diverged / failed runs
    bad_rows = []
    for lab in labels:
        for i, rec in enumerate(src.studies[lab]["records"]):
            if rec.get("status") == "complete":
                continue
            div = rec.get("divergence") or {}
            reason = div.get("check") or rec.get("error") or rec.get("message") or rec.get("status")
            bad_rows.append(
                [
                    _swatch(ctx.color(lab), lab),
                    num(rec.get("index", i)),
                    Cell(esc(rec.get("status")), cls="bad"),
                    num(div.get("time_s"), files[lab], json_key(["records", i, "divergence", "time_s"])),
                    text(reason),
                    text(json_dumps(rec.get("varied", {}))),
                ]
            )
    children = []
    if bad_rows:
        children.append(
            Section(
                ctx.anchor(title + " diverged"),
                "Diverged and failed runs",
                callout("bad", f"{len(bad_rows)} run(s) did not complete.", "They are left out of the statistics.")
                + table(
                    ["study", Cell("run", cls="num"), "status", Cell("at t [s]", cls="num"), "reason", "varied"],
                    bad_rows,
                ),
                3,
            )
        )
    # figures
    values: dict[str, tuple[str, dict[str, Any]]] = {}
    points: dict[str, tuple[str, Any, Any]] = {}
    rmse = f"rmse_after_{t0}s_rad"
    for lab in labels:
        recs = src.studies[lab]["records"]
        vals = {}
        for template, _, _ in SF.STUDY_METRICS:
            metric = template.format(t0=t0)
            try:
                vals[metric] = metric_values(recs, metric)
            except FnftsmError:
                continue
        values[lab] = (ctx.color(lab), vals)
        if rmse in vals and "chattering_Nm_per_s" in vals:
            points[lab] = (ctx.color(lab), _worst(vals["chattering_Nm_per_s"]), _worst(vals[rmse]))
    plots = {
        "distributions": SF.study_distributions(values, t0),
        "tradeoff": SF.tradeoff(
            points,
            "Tracking against chattering",
            f"Each point is one complete run (worst joint of each metric; RMSE after {t0} s). The line is the "
            "Pareto front over all runs: no run below and left of it.",
        ),
    }
    children.insert(0, Section(ctx.anchor(title + " figures"), "Figures", ctx.figure_blocks(plots), 3))
    children += ctx.replay_files(title, src.replays)
    design_html = ""
    for lab in labels:
        d = src.studies[lab]["design"]
        items = [(k, v) for k, v in d.items() if k != "base_case"]
        items += [(f"base case: {k}", v) for k, v in (d.get("base_case") or {}).items()]
        design_html += key_values(items, caption=f"Design of {esc(lab)}.")
        if "seed" in d:
            ctx.seeds.append((files[lab], "study seed", d["seed"]))
    children.append(Section(ctx.anchor(title + " design"), "Design and assumptions", design_html, 3))
    ctx.inputs += list(src.files.values())
    return Section(anchor, title, body, 2, children)


# ----------------------------------------------------------------------------- tune


def _score_table(scores: dict[str, Any], source: str, key: list[Any]) -> str:
    default, tuned = scores.get("default") or {}, scores.get("tuned") or {}
    fields = list(_SCORE_FIELDS) + [k for k in {**default, **tuned} if k not in _SCORE_FIELDS]
    rows = []
    for f in fields:
        if f not in default and f not in tuned:
            continue
        label, unit = _SCORE_FIELDS.get(f, (f.replace("_", " "), ""))
        d, t = default.get(f), tuned.get(f)
        ratio = t / d if isinstance(t, (int, float)) and isinstance(d, (int, float)) and d else None
        bad = f == "diverged"
        rows.append(
            [
                text(label, "key"),
                text(unit),
                num(d, source, json_key([*key, "default", f]), cls="num bad" if bad and d else "num"),
                num(t, source, json_key([*key, "tuned", f]), cls="num bad" if bad and t else "num"),
                Cell(fmt(ratio), cls="num ratio"),
            ]
        )
    header = [
        "quantity",
        "unit",
        Cell("default gains", cls="num"),
        Cell("tuned gains", cls="num"),
        Cell("tuned / default", cls="num"),
    ]
    return table(
        header,
        rows,
        caption="Held-out evaluation on seeds that never appear in tuning (per case the "
        "worst joint; then the median or 95th percentile over cases).",
    )


_STATES = {"COMPLETE": "complete", "INFEASIBLE": "infeasible", "INTERRUPTED": "interrupted", "RUNNING": "running"}


def _param_cell(value: str) -> Cell:
    x = as_float(value)
    return num(x) if math.isfinite(x) else text(value)


def _flatten(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(obj, dict) and obj:
        out: list[tuple[str, Any]] = []
        for k, v in obj.items():
            out += _flatten(v, f"{prefix}{k}.")
        return out
    return [(prefix.rstrip("."), obj)]


def _tune_section(ctx: _Context, src: TuneSource) -> Section:
    best = src.best
    bf = str(src.path / "best.json")
    method = str(best["method"])
    color = ctx.color(method)
    title = f"Tuning: {best['robot']}, {method}"
    anchor = ctx.anchor(title)
    body = (
        f"<p>{_swatch(color, method).html} on {esc(best['robot'])}, "
        f"scenario {esc(best.get('scenario', '–'))}, from <code>{esc(src.path)}</code>.</p>"
    )
    heldout = best.get("heldout") or {}
    for gains in ("default", "tuned"):
        n_div = (heldout.get(gains) or {}).get("diverged")
        if isinstance(n_div, (int, float)) and n_div > 0:
            body += callout("bad", f"{gains} gains:", f"{fmt(n_div)} held-out case(s) diverged.")
    body += _score_table(heldout, bf, ["heldout"])
    params = best.get("params") or {}
    body += table(
        ["parameter", Cell("tuned value", cls="num")],
        [
            [text(k, "key"), num(v, bf, json_key(["params", k])) if isinstance(v, (int, float)) else text(v)]
            for k, v in params.items()
        ],
        caption=f"Tuned parameters, from <code>{esc(bf)}</code>.",
    )
    children = []
    tuning = best.get("tuning") or {}
    minimize = True
    direction = tuning.get("direction") or tuning.get("directions")
    if isinstance(direction, str):
        minimize = direction.lower().startswith("min")
    if src.trials is not None and src.trials_file is not None:
        trials = parse_trials(src.trials, src.objectives, src.param_names)
        states: dict[str, int] = {}
        for s in trials.state:
            states[s] = states.get(s, 0) + 1
        tb = (
            "<p>"
            + ", ".join(f"{n} {esc(_STATES.get(s, s.lower()))}" for s, n in states.items())
            + f" trials in <code>{esc(src.trials_file)}</code>.</p>"
        )
        bad = [i for i in range(trials.number.size) if not trials.complete[i]]
        if bad:
            tb += callout("bad", f"{len(bad)} trial(s) failed or were infeasible.", "They count with their reason:")
            tb += table(
                [Cell("trial", cls="num"), "state", "reason"],
                [
                    [num(int(trials.number[i])), Cell(esc(trials.state[i]), cls="bad"), text(trials.reason[i] or "–")]
                    for i in bad[:200]
                ],
            )
        ok = np.flatnonzero(trials.complete)
        if ok.size:
            order = ok[np.argsort(trials.values[ok, 0] * (1 if minimize else -1))][:5]
            tb += table(
                [Cell("trial", cls="num")] + [Cell(o, cls="num") for o in trials.objectives] + list(trials.params),
                [
                    [num(int(trials.number[i]))]
                    + [num(float(v)) for v in trials.values[i]]
                    + [_param_cell(trials.params[p][i]) for p in trials.params]
                    for i in order
                ],
                caption="The best complete trials on the first objective.",
            )
        imp = param_importances(trials)
        plots = {
            "history": SF.history(trials, minimize),
            "importances": SF.importances(imp, trials.objectives[0] if trials.objectives else "objective"),
            "trial-front": SF.trial_front(trials),
        }
        children.append(Section(ctx.anchor(title + " trials"), "Trials", tb + ctx.figure_blocks(plots), 3))
    children += ctx.replay_files(title, src.replays)
    settings = [(k, best[k]) for k in best if k not in {"params", "heldout", "tuning"}] + _flatten(tuning, "tuning.")
    children.append(Section(ctx.anchor(title + " settings"), "Settings", key_values(settings), 3))
    for k, v in _flatten(tuning, "tuning."):
        if "seed" in k:
            ctx.seeds.append((bf, k, v))
    ctx.inputs.append(src.path / "best.json")
    return Section(anchor, title, body, 2, children)


# ----------------------------------------------------------------------------- compare


def _cell_label(budget: dict[str, Any] | None, default: str = "default gains") -> str:
    return default if not budget else f"{budget['metric']} ≤ {fmt(budget['value'])}"


def _verdict_text(row: dict[str, Any]) -> str:
    """A row's verdict: ``best``, ``tied x[0.8, 1.3]``, ``worse x[1.5, 2.2]`` or why it has none."""
    if row.get("feasible") is False:
        return str(row.get("reason") or "no feasible trial")
    verdict = row.get("verdict")
    if verdict is None:
        return "–"
    ci = row.get("ci95_ratio_to_best")
    if row.get("rank") == 1 or not ci:
        return str(verdict)
    return f"{verdict} ×[{fmt(ci[0])}, {fmt(ci[1])}], p = {fmt(row.get('p_value'))}"


def _compare_section(ctx: _Context, src: CompareSource) -> Section:
    data = src.data
    cf = str(src.path / "compare.json")
    title = f"Comparison: {src.path.name}"
    anchor = ctx.anchor(title)
    rows_all: list[dict[str, Any]] = data["rows"]
    for r in rows_all:
        ctx.color(str(r["method"]))
    settings = data.get("settings") or {}
    body = (
        f"<p>Every (robot, method) tuned with {fmt(data.get('trials'))} trials in scenario "
        f"{esc(data.get('scenario', '–'))} and read at the same effort budgets "
        f"(<code>{esc(settings.get('budget', '–'))}</code>), then the default gains and the gains of every budget "
        "evaluated on the same held-out cases; in each (robot, budget) cell a method is best only where the "
        f"bootstrap interval of every other's ratio of medians to it excludes 1; from <code>{esc(cf)}</code>.</p>"
    )
    n_div = sum(1 for r in rows_all if isinstance(r.get("diverged"), (int, float)) and r["diverged"] > 0)
    if n_div:
        body += callout("bad", f"{n_div} row(s) with diverged held-out cases.", "Marked in red below.")
    fields = [f for f in _SCORE_FIELDS if any(f in r for r in rows_all)]
    children = []
    for robot in dict.fromkeys(str(r["robot"]) for r in rows_all):
        rows = []
        for i, r in enumerate(rows_all):
            if str(r["robot"]) != robot:
                continue
            label = _cell_label(r.get("budget"), "default")
            cells: list[Cell | str] = [_swatch(ctx.color(str(r["method"])), str(r["method"])), text(label)]
            cells.append(text(_verdict_text(r)))
            for f in fields:
                bad = f == "diverged" and isinstance(r.get(f), (int, float)) and r[f] > 0
                cells.append(num(r.get(f), cf, json_key(["rows", i, f]), cls="num bad" if bad else "num"))
            rows.append(cells)
        header = ["method", "gains", "verdict"] + [
            Cell(
                esc(_SCORE_FIELDS[f][0]).replace(", ", ",<br>")
                + (f" [{esc(_SCORE_FIELDS[f][1])}]" if _SCORE_FIELDS[f][1] != "–" else ""),
                cls="num",
            )
            for f in fields
        ]
        summaries = [c for c in data.get("cells", []) if str(c.get("robot")) == robot]
        verdicts = "".join(
            f"<li>{esc(_cell_label(c.get('budget')))}: {esc(str(c.get('summary')))}</li>" for c in summaries
        )
        intro = f"<ul>{verdicts}</ul>" if verdicts else ""
        children.append(Section(ctx.anchor(f"{title} {robot}"), robot, intro + table(header, rows), 3))
    from fnftsm.tuning.comparison import fronts_chart

    metric = str(settings.get("budget", "chattering=auto")).partition("=")[0]
    plots = {"compare": fronts_chart(rows_all, ctx.colors, data.get("budgets") or {}, metric)}
    children.append(Section(ctx.anchor(title + " figures"), "Figures", ctx.figure_blocks(plots), 3))
    children += ctx.replay_files(title, src.replays)
    extra = [(k, v) for k, v in data.items() if k != "rows"]
    children.append(Section(ctx.anchor(title + " settings"), "Settings", key_values(extra), 3))
    ctx.inputs.append(src.path / "compare.json")
    return Section(anchor, title, body, 2, children)

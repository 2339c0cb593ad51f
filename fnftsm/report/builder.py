"""Assemble the report: one section per input, the replays, provenance, the size guard, one atomic write.

:func:`write_report` is the library function behind ``python -m fnftsm report``;
:func:`report_directory` writes ``DIR/report.html`` for a directory a command has just filled
(``examples/two_link.py --out DIR``, ``tune``, ``compare``).
"""

from __future__ import annotations

import html
import math
import os
import re
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fnftsm._io import atomic_group, check_writable
from fnftsm.errors import FnftsmError, ParameterError, ReportSizeWarning
from fnftsm.report import figures as F
from fnftsm.report.analysis import as_float, param_importances, parse_trials
from fnftsm.report.page import Cell, Section, badge, callout, esc, figure, fmt, key_values, num, table, text
from fnftsm.report.provenance import environment
from fnftsm.report.sources import (
    CompareSource,
    PaperSource,
    RunSource,
    Source,
    StudySource,
    TuneSource,
    load_sources,
)
from fnftsm.result import Result

__all__ = ["DEFAULT_HARD_MAX_BYTES", "DEFAULT_MAX_BYTES", "REPLAY_MODES", "report_directory", "write_report"]

#: Soft size limit of a report [bytes]: a replay that would take the page past it is written beside
#: the page and linked instead of embedded.
DEFAULT_MAX_BYTES = 24 * 2**20
#: Hard size limit [bytes]: a page larger than this even with every replay linked is refused.
DEFAULT_HARD_MAX_BYTES = 96 * 2**20
#: What to do with replays: embed them when they fit (``auto``), always link them, or leave them out.
REPLAY_MODES = ("auto", "link", "none")

_PLACEHOLDER = "<!--fnftsm-replay-{}-->"

#: Per-joint metrics of :func:`fnftsm.metrics.summary`: label and unit.
_METRICS: dict[str, tuple[str, str]] = {
    "first_reach_s": ("first reach |e| ≤ tol", "s"),
    "settling_s": ("settling (last exit from the band)", "s"),
    "rmse_after_{t}s_rad": ("RMSE after {t} s", "rad"),
    "max_abs_error_rad": ("max |e|", "rad"),
    "max_abs_error_after_{t}s_rad": ("max |e| after {t} s", "rad"),
    "iae_rad_s": ("integral of |e| (IAE)", "rad s"),
    "torque_rms_Nm": ("RMS torque", "N m"),
    "torque_peak_Nm": ("peak torque", "N m"),
    "chattering_Nm_per_s": ("chattering (mean |dτ/dt|)", "N m/s"),
    "observer_rmse_Nm": ("observer RMSE", "N m"),
    "saturation_fraction": ("fraction of samples saturated", "–"),
}

#: Fields of a held-out score (issue "tune and compare"): label and unit.
_SCORE_FIELDS: dict[str, tuple[str, str]] = {
    "n": ("held-out cases", "–"),
    "diverged": ("diverged", "–"),
    "rmse_median_rad": ("RMSE, median", "rad"),
    "rmse_p95_rad": ("RMSE, 95th percentile", "rad"),
    "chattering_median": ("chattering, median", "N m/s"),
    "effort_rms_median": ("RMS torque, median", "N m"),
    "peak_torque_median": ("peak torque, median", "N m"),
    "saturation_median": ("samples saturated, median", "–"),
}


def metric_label(key: str) -> tuple[str, str]:
    """Display label and unit of a metric key (``rmse_after_2s_rad`` -> ("RMSE after 2 s", "rad"))."""
    m = re.fullmatch(r"(rmse_after|max_abs_error_after)_(.+)s_rad", key)
    if m:
        template = "rmse_after_{t}s_rad" if m.group(1) == "rmse_after" else "max_abs_error_after_{t}s_rad"
        label, unit = _METRICS[template]
        return label.format(t=m.group(2)), unit
    return _METRICS.get(key, (key.replace("_", " "), ""))


# ----------------------------------------------------------------------------- context


@dataclass
class _Replay:
    """A replay to embed or link: results to record, or an existing replay file."""

    title: str
    results: list[Result] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    colors: list[str] = field(default_factory=list)
    file: Path | None = None


@dataclass
class _Context:
    fps: float
    replay_mode: str
    colors: dict[str, str] = field(default_factory=dict)
    replays: list[_Replay] = field(default_factory=list)
    run_versions: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    seeds: list[tuple[str, str, Any]] = field(default_factory=list)
    inputs: list[Path] = field(default_factory=list)
    anchors: set[str] = field(default_factory=set)
    figures: int = 0

    def color(self, label: str) -> str:
        from fnftsm.replay.scene import DEFAULT_COLORS

        if label not in self.colors:
            self.colors[label] = DEFAULT_COLORS[len(self.colors) % len(DEFAULT_COLORS)]
        return self.colors[label]

    def anchor(self, text: str) -> str:
        base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"
        out, k = base, 2
        while out in self.anchors:
            out, k = f"{base}-{k}", k + 1
        self.anchors.add(out)
        return out

    def key(self, name: str) -> str:
        self.figures += 1
        return f"{self.figures:02d}-{name}"

    def replay(self, item: _Replay) -> str:
        if self.replay_mode == "none":
            return ""
        self.replays.append(item)
        return _PLACEHOLDER.format(len(self.replays) - 1)


def _swatch(color: str, label: str) -> Cell:
    return Cell(f'<span class="swatch" style="background:{esc(color)}"></span>{esc(label)}', cls="name")


def _figures(plots: Sequence[F.Plot | None]) -> str:
    return "".join(figure(p) for p in plots if p is not None)


def _run_label(result: Result, fallback: str) -> str:
    md = result.metadata
    return str(md.get("label") or md.get("controller") or fallback)


def _status_callouts(label: str, result: Result) -> str:
    md = result.metadata
    status = md.get("status", "complete")
    if status == "complete":
        return ""
    at = md.get("diverged_at_s", md.get("interrupted_at_s", result.t[-1]))
    why = md.get("divergence") or md.get("reason") or md.get("signal") or status
    return callout(
        "bad",
        f"{label}: {status}",
        f"at t = {fmt(as_float(at))} s: {esc(why)}. The figures and the replay show the run up to that time; "
        "its metrics cover only that part.",
    )


def _run_settings(result: Result) -> list[tuple[str, Any]]:
    md = result.metadata
    keys = (
        ("robot", "robot"),
        ("controller", "controller"),
        ("mode", "mode"),
        ("control period [s]", "dt_s"),
        ("duration [s]", "duration_s"),
        ("integrator", "integrator"),
        ("reference", "reference"),
        ("disturbance", "disturbance"),
        ("torque limit [N m]", "torque_limit_Nm"),
        ("measurement noise", "noise"),
        ("initial q0 [rad]", "q0"),
        ("initial v0 [rad/s]", "v0"),
        ("plant perturbation", "plant_perturbation"),
        ("paper case", "paper_case"),
        ("command", "command"),
        ("wall time [s]", "wall_time_s"),
    )
    items = [(label, md[k]) for label, k in keys if k in md]
    params = md.get("controller_params")
    if isinstance(params, dict):
        items += [(f"controller: {k}", v) for k, v in params.items() if k != "name"]
    return items


def _series(ctx: _Context, results: dict[str, Result]) -> list[F.Series]:
    return [F.Series(label, ctx.color(label), r) for label, r in results.items()]


def _run_figures(ctx: _Context, series: list[F.Series], tol: float = 0.01) -> str:
    return _figures(
        [
            F.tracking(ctx.key("tracking"), series),
            F.error(ctx.key("error"), series, tol),
            F.torque(ctx.key("torque"), series),
            F.sliding(ctx.key("sliding"), series),
            F.observer(ctx.key("observer"), series),
            F.phase(ctx.key("phase"), series),
        ]
    )


def _note_run(ctx: _Context, where: str, result: Result) -> None:
    md = result.metadata
    if isinstance(md.get("versions"), dict):
        ctx.run_versions.append((where, md["versions"]))
    noise = md.get("noise")
    if isinstance(noise, dict) and "seed" in noise:
        ctx.seeds.append((where, "measurement noise seed", noise["seed"]))
    for item in md.get("plant_perturbation") or []:
        if isinstance(item, dict) and isinstance(item.get("random"), dict) and "seed" in item["random"]:
            ctx.seeds.append((where, "plant perturbation seed", item["random"]["seed"]))


# ----------------------------------------------------------------------------- runs


def _metrics_table(metrics: dict[str, Any], names: list[str], source: str) -> str:
    rows = []
    for key, value in metrics.items():
        if not isinstance(value, list):
            continue
        label, unit = metric_label(key)
        rows.append(
            [text(label, "key"), text(unit)]
            + [
                num(v, source, json_key([key, j]), none="never" if "reach" in key or "settling" in key else "–")
                for j, v in enumerate(value)
            ]
        )
    header = [text("metric"), text("unit")] + [Cell(esc(n), cls="num") for n in names]
    tol, t0 = metrics.get("tol_rad"), metrics.get("t0_s")
    cap = f"Metrics of the run (band tol = {fmt(tol)} rad, window t ≥ {fmt(t0)} s), from <code>{esc(source)}</code>."
    return table(header, rows, caption=cap)


def json_key(path: list[Any]) -> str:
    """The ``data-key`` of a value: its path in the JSON file, as a JSON list."""
    import json

    return json.dumps(path)


def _run_section(ctx: _Context, src: RunSource) -> Section:
    r = src.result
    label = _run_label(r, src.path.name)
    color = ctx.color(label)
    title = f"Run: {r.metadata.get('robot', '?')}, {label}"
    names = F.joint_names(r)
    body = (
        f'<p>{badge(r.metadata.get("status", "complete"))} <span class="swatch" style="background:{esc(color)}"></span>'
    )
    body += f"<code>{esc(src.path)}</code>: {r.n_samples:,} samples over {fmt(float(r.t[-1] - r.t[0]))} s.</p>"
    body += _status_callouts(label, r)
    if src.metrics is not None and src.metrics_file is not None:
        body += _metrics_table(src.metrics, names, str(src.metrics_file))
    else:
        from fnftsm import metrics

        t0 = min(2.0, float(r.t[-1]))
        if r.n_samples >= 2:
            body += _metrics_table(metrics.summary(r, t0=t0), names, f"{src.path} (computed from the run)")
    anchor = ctx.anchor(title)
    children = [
        Section(ctx.anchor(title + " figures"), "Figures", _run_figures(ctx, [F.Series(label, color, r)]), 3),
    ]
    rp = ctx.replay(_Replay(f"Replay of {label}", [r], [label], [color]))
    if rp:
        children.append(Section(ctx.anchor(title + " replay"), "Replay", rp, 3))
    children.append(
        Section(ctx.anchor(title + " settings"), "Settings and assumptions", key_values(_run_settings(r)), 3)
    )
    _note_run(ctx, str(src.path), r)
    return Section(anchor, title, body, 2, children)


# ----------------------------------------------------------------------------- paper case

_TABLE1_ROWS = (
    ("first reach |e| ≤ 0.01 rad", "s", "first_reach_s"),
    ("RMSE after 2 s", "rad", "rmse_after_2s_rad"),
    ("settling (last exit from the band)", "s", "settling_s"),
)


def _table1(ctx: _Context, table1: dict[str, Any], source: str, caption: str) -> str:
    from fnftsm.paper import PAPER_TABLE1

    methods = list(table1["methods"])
    header = [
        [text(""), text("")] + [Cell(_swatch(ctx.color(m), m).html, colspan=3) for m in methods],
        [text("quantity"), text("unit")] + [Cell(c, cls="num") for _ in methods for c in ("fnftsm", "paper", "ratio")],
    ]
    rows = []
    for label, unit, key in _TABLE1_ROWS:
        nv = max(len(table1["methods"][m].get(key) or []) for m in methods)
        for j in range(nv):
            row: list[Cell | str] = [text(f"{label}, joint {j + 1}", "key"), text(unit)]
            for m in methods:
                ours_list = table1["methods"][m].get(key) or []
                ours = ours_list[j] if j < len(ours_list) else None
                paper_list: list[Any] = list(PAPER_TABLE1.get(m, {}).get(key) or [])
                paper = paper_list[j] if j < len(paper_list) else None
                ratio = ours / paper if isinstance(ours, (int, float)) and paper else None
                row += [
                    num(ours, source, json_key(["methods", m, key, j]), none="never"),
                    Cell(fmt(paper), cls="num paper"),
                    Cell(fmt(ratio), cls="num ratio"),
                ]
            rows.append(row)
    return table(header, rows, caption=caption, cls="table1")


def _ranking(table1: dict[str, Any]) -> str:
    from fnftsm.paper import ranking_holds

    ranking = ranking_holds(table1)
    ok = all(ranking.values())
    failed = ", ".join(k for k, v in ranking.items() if not v)
    kind = "info" if ok else "warn"
    return callout(
        kind,
        "Ranking.",
        "The paper's ranking method 1 < method 3 < method 2 holds on every row of first reach and RMSE."
        if ok
        else f"The ranking method 1 < method 3 < method 2 does not hold on: {esc(failed)}.",
    )


def _diagnostics(ctx: _Context, table1: dict[str, Any], source: str) -> str:
    diag = table1.get("diagnostics")
    if not isinstance(diag, dict) or not diag:
        return ""
    fields = (
        ("peak requested torque", "N m", "peak_requested_torque_Nm"),
        ("peak applied torque", "N m", "peak_applied_torque_Nm"),
        ("fraction of samples saturated", "–", "saturation_fraction"),
    )
    methods = list(diag)
    nv = max(len(diag[m].get(k) or []) for m in methods for _, _, k in fields)
    header = [text("quantity"), text("unit")] + [Cell(_swatch(ctx.color(m), m).html, cls="num") for m in methods]
    rows = []
    for label, unit, key in fields:
        for j in range(nv):
            rows.append(
                [text(f"{label}, joint {j + 1}", "key"), text(unit)]
                + [
                    num((diag[m].get(key) or [None] * nv)[j], source, json_key(["diagnostics", m, key, j]))
                    for m in methods
                ]
            )
    return table(header, rows, caption=f"Torque diagnostics, from <code>{esc(source)}</code>.")


def _paper_section(ctx: _Context, src: PaperSource) -> Section:
    title = "Paper case: Table 1"
    anchor = ctx.anchor(title)
    t1 = str(src.path / "table1.json")
    a = src.table["assumptions"]
    mode = a.get("mode", "?")
    body = (
        f"<p>The paper's two-link arm, its three methods (eqs. 31–33), {esc(mode)} mode, "
        f"T = {fmt(a.get('duration_s'))} s, from <code>{esc(src.path)}</code>. fnftsm's values are computed by "
        "simulation; the paper's are the targets they are compared with (ratio = fnftsm / paper).</p>"
    )
    for m, r in src.results.items():
        body += _status_callouts(m, r)
    missing = [m for m in src.table["methods"] if m not in src.results]
    if missing:
        body += callout(
            "warn",
            "Runs missing.",
            f"No {', '.join(esc(m) + '.npz' for m in missing)} in the directory; "
            "the figures and the replay show the others.",
        )
    body += _table1(ctx, src.table, t1, f"Table 1 beside the paper's values, from <code>{esc(t1)}</code>.")
    body += _ranking(src.table)
    body += _diagnostics(ctx, src.table, t1)
    children = []
    if src.realistic is not None:
        rf = str(src.path / "table1_realistic.json")
        ra = src.realistic["assumptions"]
        rb = (
            f"<p>The same case at {fmt(ra.get('control_period_s'))} s sampling with the torque limits "
            f"{esc(json_dumps(ra.get('torque_limit_Nm')))} N m and measurement noise "
            f"<code>{esc(json_dumps(ra.get('noise')))}</code>.</p>"
        )
        rb += _table1(ctx, src.realistic, rf, f"Realistic conditions, from <code>{esc(rf)}</code>.")
        rb += _diagnostics(ctx, src.realistic, rf)
        rb += "<details><summary>Assumptions of the realistic run</summary>" + key_values(ra.items()) + "</details>"
        children.append(Section(ctx.anchor("realistic conditions"), "Realistic conditions", rb, 3))
    if src.results:
        series = _series(ctx, src.results)
        children.append(Section(ctx.anchor("paper figures"), "Figures", _run_figures(ctx, series), 3))
        rp = ctx.replay(
            _Replay(
                "Replay of the three methods", list(src.results.values()), list(src.results), [s.color for s in series]
            )
        )
        if rp:
            children.append(Section(ctx.anchor("paper replay"), "Replay", rp, 3))
        for m, r in src.results.items():
            _note_run(ctx, str(src.path / f"{m}.npz"), r)
    children.append(
        Section(
            ctx.anchor("paper assumptions"),
            "Assumptions",
            "<p>Every choice the paper leaves open, as the run made it.</p>" + key_values(a.items()),
            3,
        )
    )
    return Section(anchor, title, body, 2, children)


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
        for template, _, _ in F.STUDY_METRICS:
            metric = template.format(t0=t0)
            try:
                vals[metric] = metric_values(recs, metric)
            except FnftsmError:
                continue
        values[lab] = (ctx.color(lab), vals)
        if rmse in vals and "chattering_Nm_per_s" in vals:
            points[lab] = (ctx.color(lab), _worst(vals["chattering_Nm_per_s"]), _worst(vals[rmse]))
    plots = [
        F.study_distributions(ctx.key("distributions"), values, t0),
        F.tradeoff(
            ctx.key("tradeoff"),
            points,
            "Tracking against chattering",
            f"Each point is one complete run (worst joint of each metric; RMSE after {t0} s). The line is the "
            "Pareto front over all runs: no run below and left of it.",
        ),
    ]
    children.insert(0, Section(ctx.anchor(title + " figures"), "Figures", _figures(plots), 3))
    for r in src.replays:
        rp = ctx.replay(_Replay(f"Replay {r.name}", file=r))
        if rp:
            children.append(Section(ctx.anchor(title + " " + r.name), f"Replay: {r.name}", rp, 3))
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


def json_dumps(obj: Any) -> str:
    """Compact JSON for display."""
    import json

    return json.dumps(obj, separators=(", ", ": "), default=str)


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


_STATES = {"COMPLETE": "complete", "FAIL": "failed", "PRUNED": "pruned", "RUNNING": "running", "WAITING": "waiting"}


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
        f'<p><span class="swatch" style="background:{esc(color)}"></span>{esc(method)} on {esc(best["robot"])}, '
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
        trials = parse_trials(src.trials)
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
        plots = [
            F.history(ctx.key("history"), trials, minimize),
            F.importances(ctx.key("importances"), imp, trials.objectives[0] if trials.objectives else "objective"),
            F.trial_front(ctx.key("trial-front"), trials),
        ]
        children.append(Section(ctx.anchor(title + " trials"), "Trials", tb + _figures(plots), 3))
    for r in src.replays:
        rp = ctx.replay(_Replay(f"Replay {r.name}", file=r))
        if rp:
            children.append(Section(ctx.anchor(title + " " + r.name), f"Replay: {r.name}", rp, 3))
    settings = [(k, best[k]) for k in best if k not in {"params", "heldout", "tuning"}] + _flatten(tuning, "tuning.")
    children.append(Section(ctx.anchor(title + " settings"), "Settings", key_values(settings), 3))
    for k, v in _flatten(tuning, "tuning."):
        if "seed" in k:
            ctx.seeds.append((bf, k, v))
    ctx.inputs.append(src.path / "best.json")
    return Section(anchor, title, body, 2, children)


# ----------------------------------------------------------------------------- compare


def _compare_section(ctx: _Context, src: CompareSource) -> Section:
    data = src.data
    cf = str(src.path / "compare.json")
    title = f"Comparison: {src.path.name}"
    anchor = ctx.anchor(title)
    rows_all: list[dict[str, Any]] = data["rows"]
    for r in rows_all:
        ctx.color(str(r["method"]))
    body = (
        f"<p>Every (robot, method) tuned with the same budget of {fmt(data.get('trials'))} trials in scenario "
        f"{esc(data.get('scenario', '–'))}, then evaluated held out with the default and the tuned gains; "
        f"from <code>{esc(cf)}</code>.</p>"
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
            cells: list[Cell | str] = [_swatch(ctx.color(str(r["method"])), str(r["method"])), text(r["gains"])]
            for f in fields:
                bad = f == "diverged" and isinstance(r.get(f), (int, float)) and r[f] > 0
                cells.append(num(r.get(f), cf, json_key(["rows", i, f]), cls="num bad" if bad else "num"))
            rows.append(cells)
        header = ["method", "gains"] + [
            Cell(
                esc(_SCORE_FIELDS[f][0]).replace(", ", ",<br>")
                + (f" [{esc(_SCORE_FIELDS[f][1])}]" if _SCORE_FIELDS[f][1] != "–" else ""),
                cls="num",
            )
            for f in fields
        ]
        children.append(Section(ctx.anchor(f"{title} {robot}"), robot, table(header, rows), 3))
    plots = [F.compare_tradeoff(ctx.key("compare"), rows_all, ctx.colors)]
    children.append(Section(ctx.anchor(title + " figures"), "Figures", _figures(plots), 3))
    for file in src.replays:
        rp = ctx.replay(_Replay(f"Replay {file.name}", file=file))
        if rp:
            children.append(Section(ctx.anchor(title + " " + file.name), f"Replay: {file.name}", rp, 3))
    extra = [(k, v) for k, v in data.items() if k != "rows"]
    children.append(Section(ctx.anchor(title + " settings"), "Settings", key_values(extra), 3))
    ctx.inputs.append(src.path / "compare.json")
    return Section(anchor, title, body, 2, children)


# ----------------------------------------------------------------------------- provenance


def _provenance(ctx: _Context, env: dict[str, Any]) -> Section:
    git = env["git"]
    items: list[tuple[str, Any]] = [("command line", env["command"]), ("date", env["date_utc"])]
    items.append(
        ("git commit", "not a git checkout" if git is None else git["commit"] + (" (modified)" if git["dirty"] else ""))
    )
    items += [(f"version: {k}", v) for k, v in env["versions"].items()]
    items += [(f"machine: {k}", v) for k, v in env["machine"].items()]
    body = key_values(items, caption="The process that wrote this report.")
    children = []
    if ctx.run_versions:
        names = sorted({k for _, v in ctx.run_versions for k in v})
        rows = [[text(where)] + [text(v.get(k) or "–") for k in names] for where, v in ctx.run_versions]
        children.append(
            Section(ctx.anchor("provenance runs"), "Versions the runs were made with", table(["run", *names], rows), 3)
        )
    if ctx.seeds:
        rows = [[text(w), text(what), text(v)] for w, what, v in ctx.seeds]
        children.append(Section(ctx.anchor("provenance seeds"), "Seeds", table(["from", "seed", "value"], rows), 3))
    files = []
    for p in dict.fromkeys(ctx.inputs):
        try:
            st = p.stat()
        except OSError:
            continue
        files.append([text(p), num(st.st_size)])
    if files:
        children.append(
            Section(ctx.anchor("provenance inputs"), "Files read", table(["file", Cell("bytes", cls="num")], files), 3)
        )
    return Section(ctx.anchor("provenance"), "Provenance", body, 2, children)


# ----------------------------------------------------------------------------- replays


def _record(item: _Replay, fps: float, caught: list[tuple[str, type[Warning]]]) -> bytes | str:
    """The replay page's bytes, or a message saying why there is none."""
    if item.file is not None:
        try:
            return item.file.read_bytes()
        except OSError as exc:
            return f"{item.file} cannot be read ({exc})"
    from fnftsm.replay import record_replay

    with tempfile.TemporaryDirectory(prefix="fnftsm-report-") as tmp:
        with warnings.catch_warnings(record=True) as ws:
            warnings.simplefilter("always")
            try:
                path = record_replay(
                    item.results, Path(tmp) / "replay.html", fps=fps, labels=item.labels, colors=item.colors
                )
            except (FnftsmError, ValueError, OSError) as exc:
                return " ".join(str(exc).split())
        caught += [(f"{item.title}: {w.message}", w.category) for w in ws]
        return path.read_bytes()


def _mark_attachment(page: bytes) -> bytes:
    """Tag a replay written beside a report so that a later report of the directory does not take it for an input."""
    return page.replace(b"<head>", b'<head>\n<meta name="generator" content="fnftsm report attachment">', 1)


def _embed(item: _Replay, page: bytes) -> str:
    src = html.escape(page.decode("utf-8"), quote=True)
    return (
        f'<div class="replay"><iframe title="{esc(item.title)}" loading="lazy" allowfullscreen '
        f'srcdoc="{src}"></iframe></div><p class="note">{esc(item.title)}: drag to orbit, scroll to zoom; the '
        "controls (top right) play, pause and scrub the animation.</p>"
    )


def _link(item: _Replay, href: str, size: int, why: str) -> str:
    return callout(
        "info",
        f"{item.title}:",
        f'<a href="{esc(href)}">{esc(href)}</a> ({size / 2**20:.1f} MiB), in its own file: {esc(why)}. '
        "Keep it next to this page.",
    )


# ----------------------------------------------------------------------------- entry points


def _title(sources: list[Source]) -> str:
    if len(sources) == 1:
        s = sources[0]
        return {
            "paper": "fnftsm report: the paper's case",
            "run": "fnftsm report: one run",
            "study": "fnftsm report: study",
            "tune": "fnftsm report: tuning",
            "compare": "fnftsm report: comparison",
        }[s.kind]
    return f"fnftsm report: {len(sources)} inputs"


def write_report(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    title: str | None = None,
    replays: str = "auto",
    fps: float = 30.0,
    max_bytes: int = DEFAULT_MAX_BYTES,
    hard_max_bytes: int = DEFAULT_HARD_MAX_BYTES,
    argv: list[str] | None = None,
) -> Path:
    """Write one standalone HTML report of fnftsm output directories (or files).

    Each input becomes a section that adapts to what it holds (a ``simulate`` run, the paper case
    of ``examples/two_link.py --out``, Monte Carlo or other studies, a ``tune`` or ``compare``
    directory; see :mod:`fnftsm.report.sources`): summary tables with units, figures (inline SVG),
    the replay of the runs, diverged or failed runs with their time and reason, and provenance.
    The page works offline: no network, no server.

    Size guard: a replay whose embedding would take the page past ``max_bytes`` is written beside
    the page (``<name>_replay<k>.html``) and linked, with a :class:`~fnftsm.errors.ReportSizeWarning`;
    a page larger than ``hard_max_bytes`` even then is refused. All files are written together
    atomically: on any error nothing is written.

    Args:
        paths: one input path or several.
        out: the HTML file to write (``.html`` appended when missing).
        title: the page title (default: from the inputs).
        replays: ``"auto"`` (embed when they fit, else link), ``"link"`` or ``"none"``.
        fps: frame rate of recorded replays [1/s].
        max_bytes: soft size limit [bytes].
        hard_max_bytes: hard size limit [bytes], >= ``max_bytes``.
        argv: the command line to record (default ``sys.argv``).

    Returns:
        The path written.

    Raises:
        ReportInputError: an input holds nothing fnftsm wrote or a file of it is unreadable.
        MissingDependencyError: matplotlib (the ``plot`` extra) or, for replays, meshcat is missing.
        ParameterError: bad arguments, or a page past ``hard_max_bytes``.
        OutputError: ``out`` cannot be written.
    """
    if replays not in REPLAY_MODES:
        raise ParameterError(f"replays = {replays!r} is unknown; valid: {', '.join(REPLAY_MODES)}")
    for name, value in (("fps", fps), ("max_bytes", max_bytes), ("hard_max_bytes", hard_max_bytes)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ParameterError(f"{name} = {value!r} must be a finite number > 0")
    if hard_max_bytes < max_bytes:
        raise ParameterError(f"hard_max_bytes = {hard_max_bytes} must be >= max_bytes = {max_bytes}")
    target = Path(out)
    if target.is_dir():
        target = target / "report.html"
    if target.suffix.lower() not in {".html", ".htm"}:
        target = target.with_name(target.name + ".html")
    inputs = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not inputs:
        raise ParameterError("no input given; pass at least one output directory of an fnftsm command")
    sources = load_sources(inputs, exclude=[target])  # bad input fails before anything is created
    F.require_matplotlib()  # and so do a missing matplotlib and an unwritable output, before the work
    check_writable(target.parent)

    ctx = _Context(fps=float(fps), replay_mode=replays)
    builders = {
        "run": _run_section,
        "paper": _paper_section,
        "study": _study_section,
        "tune": _tune_section,
        "compare": _compare_section,
    }
    sections = []
    for src in sources:
        sections.append(builders[src.kind](ctx, src))  # type: ignore[operator]
        if isinstance(src, (RunSource,)):
            ctx.inputs += [src.path / "run.npz" if src.path.is_dir() else src.path]
            if src.metrics_file is not None:
                ctx.inputs.append(src.metrics_file)
        if isinstance(src, PaperSource):
            ctx.inputs += [src.path / "table1.json"] + [src.path / f"{m}.npz" for m in src.results]
        if isinstance(src, TuneSource) and src.trials_file is not None:
            ctx.inputs.append(src.trials_file)
    env = environment(argv)
    sections.append(_provenance(ctx, env))
    page_title = title or _title(sources)
    names = ", ".join(f"<code>{esc(p)}</code>" for p in inputs)
    subtitle = f"{esc(env['date_utc'])} · from {names}"
    version = env["versions"].get("fnftsm") or "?"
    footer = (
        f"Written by fnftsm {esc(version)} on {esc(env['date_utc'])}: one self-contained file (figures inline, "
        "replays embedded), it needs no network and no server."
    )
    from fnftsm.report.page import render_page

    page = render_page(page_title, subtitle, sections, f"fnftsm report {version}", footer)

    # Replays: embed while the page stays under max_bytes, else write beside the page and link.
    caught: list[tuple[str, type[Warning]]] = []
    pieces: dict[int, str] = {}
    attachments: dict[str, bytes] = {}
    size = len(page.encode("utf-8"))
    for k, item in enumerate(ctx.replays):
        got = _record(item, ctx.fps, caught)
        if isinstance(got, str):
            pieces[k] = callout("warn", f"{item.title}: not available.", esc(got))
            continue
        embedded = _embed(item, got) if replays == "auto" else ""
        extra = len(embedded.encode("utf-8"))
        if replays == "auto" and size + extra <= max_bytes:
            pieces[k] = embedded
            size += extra
            continue
        if item.file is not None:
            href = os.path.relpath(item.file.resolve(), target.parent.resolve())
            why = "embedding it would pass the size limit" if replays == "auto" else "replays are linked"
            pieces[k] = _link(item, href, len(got), why)
        else:
            name = f"{target.stem}_replay{len(attachments) + 1}.html"
            attachments[name] = _mark_attachment(got)
            why = (
                f"embedded, the page would be {(size + extra) / 2**20:.1f} MiB "
                f"(> max_bytes = {max_bytes / 2**20:.1f} MiB)"
                if replays == "auto"
                else "replays are linked"
            )
            pieces[k] = _link(item, name, len(got), why)
        if replays == "auto":
            warnings.warn(
                f"the report's replay '{item.title}' would take the page past max_bytes = {max_bytes / 2**20:.1f} MiB; "
                "it is linked instead of embedded (raise max_bytes to embed it)",
                ReportSizeWarning,
                stacklevel=2,
            )
        size += len(pieces[k].encode("utf-8"))
    for k, piece in pieces.items():
        page = page.replace(_PLACEHOLDER.format(k), piece, 1)
    for message, category in caught:
        warnings.warn(message, category, stacklevel=2)
    data = page.encode("utf-8")
    if len(data) > hard_max_bytes:
        raise ParameterError(
            f"the report would be {len(data) / 2**20:.1f} MiB (> hard_max_bytes = {hard_max_bytes / 2**20:.1f} MiB) "
            "with every replay linked; nothing was written. Pass fewer inputs or a larger hard_max_bytes"
        )
    with atomic_group(target.parent) as group:
        group.write(target.name, data)
        for name, blob in attachments.items():
            group.write(name, blob)
    return target


def report_directory(directory: str | os.PathLike[str], **options: Any) -> Path:
    """Write ``DIR/report.html`` from what ``DIR`` holds (for commands that have just filled it).

    Args:
        directory: an output directory of ``simulate``, ``examples/two_link.py``, ``tune``,
            ``compare`` or a study.
        **options: as :func:`write_report` (``title``, ``replays``, ``fps``, ``max_bytes`` ...).

    Returns:
        The path of the report.
    """
    d = Path(directory)
    return write_report([d], d / "report.html", **options)

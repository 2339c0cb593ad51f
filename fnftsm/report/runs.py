"""The report's sections of ``simulate`` runs and of the paper case (Table 1 beside the paper's values)."""

from __future__ import annotations

from typing import Any

from fnftsm.figures.base import Series, joint_names
from fnftsm.report.context import (
    _Context,
    _note_run,
    _Replay,
    _run_figures,
    _run_label,
    _run_settings,
    _series,
    _status_callouts,
    _swatch,
    json_dumps,
    json_key,
    metric_label,
)
from fnftsm.report.page import Cell, Section, badge, callout, esc, fmt, key_values, num, table, text
from fnftsm.report.sources import (
    PaperSource,
    RunSource,
)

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
    task = [(k, v) for k, v in metrics.items() if k.startswith(("task_", "ik_residual")) and not isinstance(v, list)]
    for key, value in task:  # tool-path runs: one value per run, not per joint
        if key == "task_frame":
            continue
        unit = "mm" if key.endswith("_mm") else "deg"
        label = key.removesuffix("_mm").removesuffix("_deg").replace("_", " ")
        rows.append(
            [text(label, "key"), text(unit), num(value, source, json_key([key]), none="–")]
            + [text("")] * (len(names) - 1)
        )
    header = [text("metric"), text("unit")] + [Cell(esc(n), cls="num") for n in names]
    tol, t0 = metrics.get("tol_rad"), metrics.get("t0_s")
    cap = f"Metrics of the run (band tol = {fmt(tol)} rad, window t ≥ {fmt(t0)} s), from <code>{esc(source)}</code>."
    return table(header, rows, caption=cap)


def _run_section(ctx: _Context, src: RunSource) -> Section:
    r = src.result
    label = _run_label(r, src.path.name)
    color = ctx.color(label)
    title = f"Run: {r.metadata.get('robot', '?')}, {label}"
    names = joint_names(r)
    body = (
        f'<p>{badge(r.metadata.get("status", "complete"))} <span class="swatch" style="background:{esc(color)}"></span>'
    )
    body += f"<code>{esc(src.path)}</code>: {r.n_samples:,} samples over {fmt(float(r.t[-1] - r.t[0]))} s.</p>"
    body += _status_callouts(label, r)
    if src.metrics is not None and src.metrics_file is not None:
        body += _metrics_table(src.metrics, names, str(src.metrics_file))
    else:
        from fnftsm import metrics

        t0 = float(r.t[0]) + metrics.default_metric_t0(float(r.t[-1] - r.t[0]))  # never the last sample alone
        if r.n_samples >= 2:
            computed = metrics.summary(r, t0=t0)
            if r.follows_tool_path:
                from fnftsm.dynamics import rebuild_robot
                from fnftsm.task.metrics import task_summary

                computed.update(task_summary(r, rebuild_robot(r.metadata["robot_spec"], geometry=False), t0))
            body += _metrics_table(computed, names, f"{src.path} (computed from the run)")
    anchor = ctx.anchor(title)
    children = [
        Section(ctx.anchor(title + " figures"), "Figures", _run_figures(ctx, [Series(label, color, r)]), 3),
    ]
    children += ctx.replay_sections(title + " replay", "Replay", _Replay(f"Replay of {label}", [r], [label], [color]))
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
        item = _Replay(
            "Replay of the three methods", [*src.results.values()], [*src.results], [s.color for s in series]
        )
        children += ctx.replay_sections("paper replay", "Replay", item)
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

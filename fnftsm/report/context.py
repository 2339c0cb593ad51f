"""The state shared by the sections of a report: colours per method, anchors, replays to record, provenance."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fnftsm.figures import runs as charts
from fnftsm.figures.analysis import as_float
from fnftsm.figures.base import DEFAULT_COLORS, Chart, Series
from fnftsm.report.page import Cell, Section, callout, esc, figure, fmt
from fnftsm.result import Result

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
    "task_rmse_median_mm": ("tool RMSE, median", "mm"),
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

    def figure_blocks(self, charts: dict[str, Chart | None]) -> str:
        """The figure blocks of ``charts`` (name -> chart or None), each under a numbered key unique in the page."""
        out = ""
        for name, chart in charts.items():
            self.figures += 1
            out += figure(f"{self.figures:02d}-{name}", chart)
        return out

    def replay_sections(self, anchor: str, title: str, item: _Replay) -> list[Section]:
        """The subsection holding the placeholder of ``item``'s replay, or none when replays are left out."""
        if self.replay_mode == "none":
            return []
        self.replays.append(item)
        return [Section(self.anchor(anchor), title, _PLACEHOLDER.format(len(self.replays) - 1), 3)]

    def replay_files(self, title: str, files: Sequence[Path]) -> list[Section]:
        """One replay subsection per replay file of a directory."""
        return [
            s
            for f in files
            for s in self.replay_sections(f"{title} {f.name}", f"Replay: {f.name}", _Replay(f"Replay {f.name}", file=f))
        ]


def _swatch(color: str, label: str) -> Cell:
    return Cell(f'<span class="swatch" style="background:{esc(color)}"></span>{esc(label)}', cls="name")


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


def _series(ctx: _Context, results: dict[str, Result]) -> list[Series]:
    return [Series(label, ctx.color(label), r) for label, r in results.items()]


def _run_figures(ctx: _Context, series: list[Series], tol: float = 0.01) -> str:
    return ctx.figure_blocks(
        {
            "tracking": charts.tracking(series),
            "error": charts.error(series, tol),
            "torque": charts.torque(series),
            "sliding": charts.sliding(series),
            "observer": charts.observer(series),
            "phase": charts.phase(series),
            **_task_charts(series),
        }
    )


def _task_charts(series: list[Series]) -> dict[str, Chart | None]:
    """Tool error over time and the path from above, for runs that followed a tool path."""
    if not any(s.result.follows_tool_path for s in series):
        return {}
    from fnftsm.figures import task

    return {"task_error": task.task_error(series), "task_path": task.task_top_view(series)}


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


def json_key(path: list[Any]) -> str:
    """The ``data-key`` of a value: its path in the JSON file, as a JSON list."""
    import json

    return json.dumps(path)


def json_dumps(obj: Any) -> str:
    """Compact JSON for display."""
    import json

    return json.dumps(obj, separators=(", ", ": "), default=str)

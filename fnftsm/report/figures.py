"""The report's figures of runs, drawn with matplotlib's SVG backend and inlined in the page.

Studies, tuning and comparisons have theirs in :mod:`fnftsm.report.study_figures`. Every function
returns a :class:`Plot` (title, caption, SVG text) or None when the figure does not apply (no
sliding variable, no observer, continuous joints for a tracking plot...). Curves are decimated
before drawing (min/max per bin, or the upper envelope on log scales) so that a figure's size does
not grow with the run's length. Colours are per method, the same as the replay's. matplotlib is
imported when a figure is drawn; without it the report cannot be written
(:class:`~fnftsm.errors.MissingDependencyError` names the ``plot`` extra).
"""

from __future__ import annotations

import contextlib
import io
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm.errors import require
from fnftsm.report.analysis import envelope, minmax_decimate
from fnftsm.result import Result

__all__ = ["Plot", "Series", "joint_names", "require_matplotlib"]

FloatArray = NDArray[np.float64]

#: Samples per drawn curve (a 10 s run at 1 kHz has 10,001).
MAX_POINTS = 2400
#: Width of a full-width figure [in] (at 96 px/in, about the page's text column).
WIDTH_IN = 10.0

_STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    # A fixed title position: placing titles above tick labels automatically costs a third of the drawing time.
    "axes.titley": 1.0,
    "axes.titlepad": 5.0,
    "axes.labelsize": 9.0,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
    "lines.linewidth": 1.1,
    "svg.fonttype": "none",
    # Joint, link and run names are user text: a valid URDF joint name such as "j$^$" is not mathtext
    # (matplotlib raised a ParseSyntaxException and the page was not written); every label is literal.
    "text.parse_math": False,
    "font.family": "sans-serif",
    "font.sans-serif": ["DejaVu Sans", "Helvetica", "Arial"],
}
_REFERENCE = {"color": "#222222", "linestyle": (0, (4, 2)), "linewidth": 1.0}
_LIMIT = {"color": "#c0392b", "linestyle": ":", "linewidth": 1.0}


@dataclass
class Series:
    """One run in a figure: its label, its colour ("#rrggbb") and its result."""

    label: str
    color: str
    result: Result


@dataclass
class Plot:
    """A drawn figure."""

    key: str
    title: str
    caption: str
    svg: str


def require_matplotlib() -> Any:
    """matplotlib, or :class:`~fnftsm.errors.MissingDependencyError` naming the ``plot`` extra."""
    return require("matplotlib", "plot", "the HTML report's figures")


#: Figure margins [in]: left, right, bottom, top (room for the legend), and between panels.
_MARGIN = {"left": 0.8, "right": 0.2, "bottom": 0.5, "top": 0.62, "wspace": 0.75, "hspace": 0.62}


@contextlib.contextmanager
def _figure(
    key: str, nrows: int, ncols: int, height: float, left: float | None = None, **kwargs: Any
) -> Iterator[tuple[Any, Any]]:
    # Fixed margins instead of a layout engine: constrained layout doubles the drawing time.
    mpl = require_matplotlib()
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    with mpl.rc_context({**_STYLE, "svg.hashsalt": f"fnftsm-report-{key}"}):
        fig = Figure(figsize=(WIDTH_IN, height))
        m = dict(_MARGIN) if left is None else {**_MARGIN, "left": left}
        panel_w = (WIDTH_IN - m["left"] - m["right"] - (ncols - 1) * m["wspace"]) / ncols
        panel_h = (height - m["bottom"] - m["top"] - (nrows - 1) * m["hspace"]) / nrows
        fig.subplots_adjust(
            left=m["left"] / WIDTH_IN,
            right=1 - m["right"] / WIDTH_IN,
            bottom=m["bottom"] / height,
            top=1 - m["top"] / height,
            wspace=m["wspace"] / panel_w,
            hspace=m["hspace"] / panel_h,
        )
        axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False, **kwargs))
        for ax in axes.flat:  # fewer ticks: each one is a few artists to lay out
            ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
            ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
        yield fig, axes


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_label(value: float, _pos: Any = None) -> str:
    """Tick label in plain text: 10ⁿ, m·10ⁿ, or the number itself between 0.01 and 10⁴ (no mathtext parse)."""
    if value == 0:
        return "0"
    sign = "−" if value < 0 else ""
    a = abs(value)
    e = math.floor(math.log10(a) + 1e-9)
    m = a / 10.0**e
    if abs(m - round(m)) > 1e-6 * m:
        return ""
    if 1e-2 <= a < 1e4:
        return sign + f"{a:g}"
    power = "10" + str(e).translate(_SUPERSCRIPT)
    return sign + (power if round(m) == 1 else f"{round(m)}·{power}")


def _log(ax: Any, axis: str = "y", linthresh: float | None = None) -> None:
    """A log (or, with ``linthresh``, symmetric log) axis with few ticks and plain-text labels.

    Call it after plotting: a range of less than two decades gets ticks at 1, 2 and 5 times the
    powers of ten, so that it is never left without a label.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator, SymmetricalLogLocator

    target = ax.yaxis if axis == "y" else ax.xaxis
    if linthresh is None:
        lim = ax.dataLim.intervaly if axis == "y" else ax.dataLim.intervalx
        lo, hi = (float(v) for v in lim)
        narrow = lo > 0 and math.isfinite(lo) and math.isfinite(hi) and hi / lo < 100
        (ax.set_yscale if axis == "y" else ax.set_xscale)("log")
        target.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if narrow else (1.0,), numticks=7))
    else:
        (ax.set_yscale if axis == "y" else ax.set_xscale)("symlog", linthresh=linthresh)
        target.set_major_locator(SymmetricalLogLocator(base=10, linthresh=linthresh, subs=[1.0]))
    target.set_minor_locator(NullLocator())
    target.set_major_formatter(FuncFormatter(_power_label))


def _xlabel(ax: Any, label: str) -> None:
    """The x label, on the panels of the bottom row only (shared axes)."""
    spec = ax.get_subplotspec()
    if spec is None or spec.is_last_row():
        ax.set_xlabel(label)


_SIZE = re.compile(r'<svg([^>]*?)\swidth="([\d.]+)pt"\s+height="([\d.]+)pt"')


def _svg(fig: Any, key: str) -> str:
    mpl = require_matplotlib()
    buf = io.StringIO()
    with mpl.rc_context({**_STYLE, "svg.hashsalt": f"fnftsm-report-{key}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "fnftsm report (matplotlib)"})
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    # Scale with the page: the drawn size comes from the viewBox and the CSS width.
    return _SIZE.sub(r'<svg\1 class="figure" data-key="' + key + r'" data-width-pt="\2" data-height-pt="\3"', text, 1)


def _plot(key: str, title: str, caption: str, fig: Any) -> Plot:
    return Plot(key, title, caption, _svg(fig, key))


def _joint_grid(nv: int) -> tuple[int, int]:
    ncols = min(nv, 3)
    return math.ceil(nv / ncols), ncols


def joint_names(result: Result) -> list[str]:
    """The joint names a result carries, else "joint 1", "joint 2", ..."""
    names = result.metadata.get("joint_names")
    if isinstance(names, list) and len(names) == result.nv:
        return [str(n) for n in names]
    return [f"joint {j + 1}" for j in range(result.nv)]


def _legend(fig: Any, axes: Any) -> None:
    handles, labels = axes.flat[0].get_legend_handles_labels()
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(
            list(seen.values()),
            list(seen),
            loc="upper center",
            ncols=min(len(seen), 6),
            bbox_to_anchor=(0.5, 1.0),
            borderaxespad=0.2,
        )
    del handles, labels


def _hide_unused(axes: Any, used: int) -> None:
    for ax in axes.flat[used:]:
        ax.set_visible(False)


# ----------------------------------------------------------------------------- runs


def tracking(key: str, series: Sequence[Series]) -> Plot | None:
    """Joint positions against the reference, one panel per joint (revolute/prismatic joints only)."""
    first = series[0].result
    if any(s.result.nq != s.result.nv for s in series):
        return None
    nv = first.nv
    nrows, ncols = _joint_grid(nv)
    with _figure(key, nrows, ncols, 1.0 + 2.3 * nrows, sharex=True) as (fig, axes):
        names = joint_names(first)
        for j in range(nv):
            ax = axes.flat[j]
            ax.plot(*minmax_decimate(first.t, first.q_ref[:, j], MAX_POINTS), label="reference q_ref", **_REFERENCE)
            for s in series:
                ax.plot(*minmax_decimate(s.result.t, s.result.q[:, j], MAX_POINTS), color=s.color, label=s.label)
            ax.set_title(names[j])
            ax.set_ylabel("q [rad]")
            _xlabel(ax, "time [s]")
        _hide_unused(axes, nv)
        _legend(fig, axes)
        return _plot(key, "Joint tracking", "Joint positions q(t) against the reference q_ref(t) (dashed).", fig)


@contextlib.contextmanager
def _log_magnitude(key: str, series: Sequence[Series], signal: str, ylabel: str) -> Iterator[tuple[Any, Any]]:
    """A figure of |signal| per joint on log scales, each series' windowed maximum (zeros left out)."""
    first = series[0].result
    nv = first.nv
    nrows, ncols = _joint_grid(nv)
    with _figure(key, nrows, ncols, 1.0 + 2.3 * nrows, sharex=True, sharey=True) as (fig, axes):
        names = joint_names(first)
        for j in range(nv):
            ax = axes.flat[j]
            for s in series:
                t, y = envelope(s.result.t, np.abs(getattr(s.result, signal)[:, j]), MAX_POINTS // 2)
                ax.plot(t, np.where(y > 0, y, np.nan), color=s.color, label=s.label)
            _log(ax)
            ax.set_title(names[j])
            ax.set_ylabel(ylabel)
            _xlabel(ax, "time [s]")
        _hide_unused(axes, nv)
        yield fig, axes


def error(key: str, series: Sequence[Series], tol: float = 0.01) -> Plot:
    """Tracking error magnitude |e| on a log scale, one panel per joint, with the ±tol band's edge."""
    first = series[0].result
    with _log_magnitude(key, series, "e", "|e| [rad]") as (fig, axes):
        for ax in axes.flat[: first.nv]:
            ax.axhline(tol, label=f"|e| = {tol:g} rad", **_LIMIT)
        _legend(fig, axes)
        width = (first.t[-1] - first.t[0]) / max(1, MAX_POINTS // 2)
        return _plot(
            key,
            "Tracking error (log scale)",
            f"|e| = |q_ref - q| per joint: its maximum over windows of {1e3 * width:.3g} ms, so the dips at "
            f"each sign change do not hide how large the error is. Dotted: the {tol:g} rad band of the "
            "first-reach time.",
            fig,
        )


def _torque_limit(result: Result) -> FloatArray | None:
    lim = result.metadata.get("torque_limit_Nm")
    if lim is None:
        return None
    arr = np.broadcast_to(np.asarray(lim, dtype=float), (result.nv,))
    return arr if np.all(np.isfinite(arr)) else None


def _body_range(t: FloatArray, *ys: FloatArray) -> float:
    """A y half-range that shows the run after its initial kick (99.5 % quantile beyond the first 0.2 s)."""
    keep = t > t[0] + 0.2 if (t[-1] - t[0]) > 0.4 else np.ones(t.size, dtype=bool)
    vals = np.concatenate([np.abs(y[keep]) for y in ys])
    vals = vals[np.isfinite(vals)]
    return float(np.quantile(vals, 0.995)) * 1.25 if vals.size else 1.0


def torque(key: str, series: Sequence[Series]) -> Plot:
    """Applied torque (solid) and commanded torque (grey) per joint with the torque limits, per run."""
    nv = series[0].result.nv
    per_run = len(series) > 1 and nv <= 3
    nrows, ncols = (len(series), nv) if per_run else _joint_grid(nv)
    panels = [(s, j) for s in series for j in range(nv)] if per_run else [(series[0], j) for j in range(nv)]
    with _figure(key, nrows, ncols, 1.0 + 2.1 * nrows, sharex=True) as (fig, axes):
        notes = []
        for k, (s, j) in enumerate(panels):
            r = s.result
            ax = axes.flat[k]
            lim = _torque_limit(r)
            saturated = bool(np.any(r.tau[:, j] != r.tau_cmd[:, j]))
            if saturated:
                ax.plot(*minmax_decimate(r.t, r.tau_cmd[:, j], MAX_POINTS), color="#9a9a9a", lw=0.8, label="commanded")
            ax.plot(*minmax_decimate(r.t, r.tau[:, j], MAX_POINTS), color=s.color, label=f"applied ({s.label})")
            half = _body_range(r.t, r.tau[:, j], r.tau_cmd[:, j] if saturated else r.tau[:, j])
            if lim is not None:
                ax.axhline(lim[j], label="torque limit", **_LIMIT)
                ax.axhline(-lim[j], **_LIMIT)
                half = max(half, 1.1 * lim[j]) if half > 0.5 * lim[j] else half
            peak_cmd = float(np.max(np.abs(r.tau_cmd[:, j])))
            ax.set_ylim(-half, half)
            if peak_cmd > half:
                at = float(r.t[int(np.argmax(np.abs(r.tau_cmd[:, j])))])
                ax.text(
                    0.99,
                    0.97,
                    f"off scale: peak |τ_cmd| = {peak_cmd:.3g} N m at t = {at:.3g} s",
                    transform=ax.transAxes,
                    ha="right",
                    va="top",
                    fontsize=7.5,
                    color="#555555",
                )
                notes.append(s.label)
            ax.set_title(f"{s.label} · {joint_names(r)[j]}" if per_run else joint_names(r)[j])
            ax.set_ylabel("τ [N m]")
            _xlabel(ax, "time [s]")
        _hide_unused(axes, len(panels))
        _legend(fig, axes)
        caption = "Applied torque τ (after saturation) and, where they differ, the commanded torque τ_cmd (grey)."
        caption += " Dotted: the torque limits." if any(_torque_limit(s.result) is not None for s in series) else ""
        if notes:
            caption += " The y range leaves out the initial kick; its peak is written in the panel."
        return _plot(key, "Applied and commanded torque", caption, fig)


def sliding(key: str, series: Sequence[Series]) -> Plot | None:
    """Sliding variable |s| on a log scale per joint (runs whose controller has one)."""
    used = [s for s in series if np.any(s.result.s != 0)]
    if not used:
        return None
    with _log_magnitude(key, used, "s", "|s| [rad/s]") as (fig, axes):
        _legend(fig, axes)
        return _plot(
            key,
            "Sliding variable (log scale)",
            "Magnitude of each method's sliding variable s (its own surface; the paper's eq. 12 for the "
            "fractional methods), maximum over short windows.",
            fig,
        )


def observer(key: str, series: Sequence[Series]) -> Plot | None:
    """Observer estimate tau_hat against the true disturbance tau_dist (top row) and the estimation error (bottom)."""
    used = [s for s in series if np.any(s.result.tau_hat != 0)]
    if not used:
        return None
    first = used[0].result
    nv = first.nv
    ncols = min(nv, 3)
    groups = math.ceil(nv / ncols)
    with _figure(key, 2 * groups, ncols, 1.0 + 2.2 * 2 * groups, sharex=True) as (fig, axes):
        names = joint_names(first)
        for j in range(nv):
            g, c = divmod(j, ncols)
            ax, ax_err = axes[2 * g, c], axes[2 * g + 1, c]
            ax.plot(
                *minmax_decimate(first.t, first.tau_dist[:, j], MAX_POINTS), label="true disturbance τ_d", **_REFERENCE
            )
            for s in used:
                r = s.result
                ax.plot(
                    *minmax_decimate(r.t, r.tau_hat[:, j], MAX_POINTS), color=s.color, label=f"estimate ({s.label})"
                )
                t, y = envelope(r.t, np.abs(r.tau_hat[:, j] - r.tau_dist[:, j]), MAX_POINTS // 2)
                ax_err.plot(t, np.where(y > 0, y, np.nan), color=s.color)
            half = _body_range(first.t, first.tau_dist[:, j], *(s.result.tau_hat[:, j] for s in used))
            ax.set_ylim(-half, half)
            ax.set_title(names[j])
            ax.set_ylabel("τ_d, τ̂ [N m]")
            _log(ax_err)
            ax_err.set_ylabel("|τ̂ − τ_d| [N m]")
            _xlabel(ax_err, "time [s]")
        for j in range(nv, groups * ncols):
            g, c = divmod(j, ncols)
            axes[2 * g, c].set_visible(False)
            axes[2 * g + 1, c].set_visible(False)
        _legend(fig, axes)
        return _plot(
            key,
            "Disturbance observer",
            "Top: the observer's estimate τ̂ (eq. 18) against the true disturbance τ_d (dashed; the y range "
            "leaves out the first 0.2 s). Bottom: the estimation error |τ̂ − τ_d|, maximum over short windows.",
            fig,
        )


def _symlog_ticks(ax: Any, axis: str, values: FloatArray, linthresh: float) -> None:
    """At most about four decades labelled on each side of zero."""
    from matplotlib.ticker import FixedLocator

    top = float(np.nanmax(np.abs(values))) if values.size else 1.0
    lo, hi = (
        math.ceil(math.log10(linthresh)),
        max(math.ceil(math.log10(max(top, linthresh))), math.ceil(math.log10(linthresh))),
    )
    step = max(1, math.ceil((hi - lo + 1) / 4))
    decades = [10.0**k for k in range(hi, lo - 1, -step)]
    ticks = sorted([0.0] + decades + [-d for d in decades])
    (ax.yaxis if axis == "y" else ax.xaxis).set_major_locator(FixedLocator(ticks))


def phase(key: str, series: Sequence[Series]) -> Plot | None:
    """Phase portraits (e, de/dt) per joint on symmetric-log axes (robots with up to 3 joints)."""
    nv = series[0].result.nv
    if nv > 3:
        return None
    with _figure(key, 1, nv, 3.6) as (fig, axes):
        for j in range(nv):
            ax = axes.flat[j]
            for s in series:
                r = s.result
                step = max(1, r.n_samples // MAX_POINTS)
                e = r.e[::step, j]
                de = (r.v_ref - r.v)[::step, j]
                ax.plot(e, de, color=s.color, lw=0.8, label=s.label)
                ax.plot(e[:1], de[:1], "o", color=s.color, ms=4)
            _log(ax, "x", linthresh=1e-4)
            _log(ax, "y", linthresh=1e-3)
            es = np.concatenate([s.result.e[:, j] for s in series])
            des = np.concatenate([(s.result.v_ref - s.result.v)[:, j] for s in series])
            _symlog_ticks(ax, "x", es, 1e-4)
            _symlog_ticks(ax, "y", des, 1e-3)
            ax.set_title(joint_names(series[0].result)[j])
            ax.set_xlabel("e [rad]")
            ax.set_ylabel("de/dt [rad/s]")
        _legend(fig, axes)
        return _plot(
            key,
            "Phase portraits",
            "Error e against its rate de/dt = v_ref - v from the initial state (dot) towards the origin; "
            "symmetric-log axes (linear below 1e-4 rad and 1e-3 rad/s).",
            fig,
        )

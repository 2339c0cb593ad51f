"""Figures of runs: tracking, error, torque, sliding variable, observer, phase portraits.

Each function takes :class:`~fnftsm.figures.base.Series` (a label, a colour, a
:class:`~fnftsm.Result`) and returns a :class:`~fnftsm.figures.base.Chart` (the matplotlib figure,
its title and caption), or None when the figure does not apply (no sliding variable, no observer,
continuous joints for a tracking plot...). Curves are decimated before drawing (min/max per bin,
or the upper envelope on log scales) so that a figure's size does not grow with the run's length.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from fnftsm.figures.analysis import envelope, minmax_decimate
from fnftsm.figures.base import (
    LIMIT,
    MAX_POINTS,
    REFERENCE,
    Chart,
    FloatArray,
    Series,
    figure,
    hide_unused,
    joint_grid,
    joint_names,
    legend,
    log_axis,
    xlabel,
)
from fnftsm.result import Result

__all__ = ["error", "observer", "phase", "sliding", "torque", "tracking"]


def tracking(series: Sequence[Series]) -> Chart | None:
    """Joint positions against the reference, one panel per joint (revolute/prismatic joints only)."""
    first = series[0].result
    if any(s.result.nq != s.result.nv for s in series):
        return None
    nv = first.nv
    nrows, ncols = joint_grid(nv)
    with figure(nrows, ncols, 1.0 + 2.3 * nrows, sharex=True) as (fig, axes):
        names = joint_names(first)
        for j in range(nv):
            ax = axes.flat[j]
            ax.plot(*minmax_decimate(first.t, first.q_ref[:, j], MAX_POINTS), label="reference q_ref", **REFERENCE)
            for s in series:
                ax.plot(*minmax_decimate(s.result.t, s.result.q[:, j], MAX_POINTS), color=s.color, label=s.label)
            ax.set_title(names[j])
            ax.set_ylabel("q [rad]")
            xlabel(ax, "time [s]")
        hide_unused(axes, nv)
        legend(fig, axes)
        return Chart(fig, "Joint tracking", "Joint positions q(t) against the reference q_ref(t) (dashed).")


@contextlib.contextmanager
def _log_magnitude(series: Sequence[Series], signal: str, ylabel: str) -> Iterator[tuple[Any, Any]]:
    """A figure of |signal| per joint on log scales, each series' windowed maximum (zeros left out)."""
    first = series[0].result
    nv = first.nv
    nrows, ncols = joint_grid(nv)
    with figure(nrows, ncols, 1.0 + 2.3 * nrows, sharex=True, sharey=True) as (fig, axes):
        names = joint_names(first)
        for j in range(nv):
            ax = axes.flat[j]
            for s in series:
                t, y = envelope(s.result.t, np.abs(getattr(s.result, signal)[:, j]), MAX_POINTS // 2)
                ax.plot(t, np.where(y > 0, y, np.nan), color=s.color, label=s.label)
            log_axis(ax)
            ax.set_title(names[j])
            ax.set_ylabel(ylabel)
            xlabel(ax, "time [s]")
        hide_unused(axes, nv)
        yield fig, axes


def error(series: Sequence[Series], tol: float = 0.01) -> Chart:
    """Tracking error magnitude |e| on a log scale, one panel per joint, with the ±tol band's edge."""
    first = series[0].result
    with _log_magnitude(series, "e", "|e| [rad]") as (fig, axes):
        for ax in axes.flat[: first.nv]:
            ax.axhline(tol, label=f"|e| = {tol:g} rad", **LIMIT)
        legend(fig, axes)
        width = (first.t[-1] - first.t[0]) / max(1, MAX_POINTS // 2)
        return Chart(
            fig,
            "Tracking error (log scale)",
            f"|e| = |q_ref - q| per joint: its maximum over windows of {1e3 * width:.3g} ms, so the dips at "
            f"each sign change do not hide how large the error is. Dotted: the {tol:g} rad band of the "
            "first-reach time.",
        )


def _torque_limit(result: Result) -> FloatArray | None:
    lim = result.metadata.get("torque_limit_Nm")
    if lim is None:
        return None
    values = [np.inf if x is None else x for x in np.atleast_1d(np.asarray(lim, dtype=object))]
    arr = np.broadcast_to(np.asarray(values, dtype=float), (result.nv,))
    return arr if np.any(np.isfinite(arr)) else None  # null or inf: no limit on that joint


def _body_range(t: FloatArray, *ys: FloatArray) -> float:
    """A y half-range that shows the run after its initial kick (99.5 % quantile beyond the first 0.2 s)."""
    keep = t > t[0] + 0.2 if (t[-1] - t[0]) > 0.4 else np.ones(t.size, dtype=bool)
    vals = np.concatenate([np.abs(y[keep]) for y in ys])
    vals = vals[np.isfinite(vals)]
    return float(np.quantile(vals, 0.995)) * 1.25 if vals.size else 1.0


def torque(series: Sequence[Series]) -> Chart:
    """Applied torque (solid) and commanded torque (grey) per joint with the torque limits, per run."""
    nv = series[0].result.nv
    per_run = len(series) > 1 and nv <= 3
    nrows, ncols = (len(series), nv) if per_run else joint_grid(nv)
    panels = [(s, j) for s in series for j in range(nv)] if per_run else [(series[0], j) for j in range(nv)]
    with figure(nrows, ncols, 1.0 + 2.1 * nrows, sharex=True) as (fig, axes):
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
            if lim is not None and np.isfinite(lim[j]):
                ax.axhline(lim[j], label="torque limit", **LIMIT)
                ax.axhline(-lim[j], **LIMIT)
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
            xlabel(ax, "time [s]")
        hide_unused(axes, len(panels))
        legend(fig, axes)
        caption = "Applied torque τ (after saturation) and, where they differ, the commanded torque τ_cmd (grey)."
        caption += " Dotted: the torque limits." if any(_torque_limit(s.result) is not None for s in series) else ""
        if notes:
            caption += " The y range leaves out the initial kick; its peak is written in the panel."
        return Chart(fig, "Applied and commanded torque", caption)


def sliding(series: Sequence[Series]) -> Chart | None:
    """Sliding variable |s| on a log scale per joint (runs whose controller has one)."""
    used = [s for s in series if np.any(s.result.s != 0)]
    if not used:
        return None
    with _log_magnitude(used, "s", "|s| [rad/s]") as (fig, axes):
        legend(fig, axes)
        return Chart(
            fig,
            "Sliding variable (log scale)",
            "Magnitude of each method's sliding variable s (its own surface; the paper's eq. 12 for the "
            "fractional methods), maximum over short windows.",
        )


def observer(series: Sequence[Series]) -> Chart | None:
    """Observer estimate tau_hat against the true disturbance tau_dist (top row) and the estimation error (bottom)."""
    used = [s for s in series if np.any(s.result.tau_hat != 0)]
    if not used:
        return None
    first = used[0].result
    nv = first.nv
    ncols = min(nv, 3)
    groups = math.ceil(nv / ncols)
    with figure(2 * groups, ncols, 1.0 + 2.2 * 2 * groups, sharex=True) as (fig, axes):
        names = joint_names(first)
        for j in range(nv):
            g, c = divmod(j, ncols)
            ax, ax_err = axes[2 * g, c], axes[2 * g + 1, c]
            ax.plot(
                *minmax_decimate(first.t, first.tau_dist[:, j], MAX_POINTS), label="true disturbance τ_d", **REFERENCE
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
            log_axis(ax_err)
            ax_err.set_ylabel("|τ̂ − τ_d| [N m]")
            xlabel(ax_err, "time [s]")
        for j in range(nv, groups * ncols):
            g, c = divmod(j, ncols)
            axes[2 * g, c].set_visible(False)
            axes[2 * g + 1, c].set_visible(False)
        legend(fig, axes)
        return Chart(
            fig,
            "Disturbance observer",
            "Top: the observer's estimate τ̂ (eq. 18) against the true disturbance τ_d (dashed; the y range "
            "leaves out the first 0.2 s). Bottom: the estimation error |τ̂ − τ_d|, maximum over short windows.",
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


def phase(series: Sequence[Series]) -> Chart | None:
    """Phase portraits (e, de/dt) per joint on symmetric-log axes (robots with up to 3 joints)."""
    nv = series[0].result.nv
    if nv > 3:
        return None
    with figure(1, nv, 3.6) as (fig, axes):
        for j in range(nv):
            ax = axes.flat[j]
            for s in series:
                r = s.result
                step = max(1, r.n_samples // MAX_POINTS)
                e = r.e[::step, j]
                de = (r.v_ref - r.v)[::step, j]
                ax.plot(e, de, color=s.color, lw=0.8, label=s.label)
                ax.plot(e[:1], de[:1], "o", color=s.color, ms=4)
            log_axis(ax, "x", linthresh=1e-4)
            log_axis(ax, "y", linthresh=1e-3)
            es = np.concatenate([s.result.e[:, j] for s in series])
            des = np.concatenate([(s.result.v_ref - s.result.v)[:, j] for s in series])
            _symlog_ticks(ax, "x", es, 1e-4)
            _symlog_ticks(ax, "y", des, 1e-3)
            ax.set_title(joint_names(series[0].result)[j])
            ax.set_xlabel("e [rad]")
            ax.set_ylabel("de/dt [rad/s]")
        legend(fig, axes)
        return Chart(
            fig,
            "Phase portraits",
            "Error e against its rate de/dt = v_ref - v from the initial state (dot) towards the origin; "
            "symmetric-log axes (linear below 1e-4 rad and 1e-3 rad/s).",
        )

"""What every figure shares: the house style, the panel grid, log axes with plain-text labels, the legend.

matplotlib is imported when a figure is drawn; without it :func:`require_matplotlib` raises
:class:`~fnftsm.errors.MissingDependencyError` naming the ``plot`` extra.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fnftsm.errors import require
from fnftsm.result import Result

__all__ = [
    "DEFAULT_COLORS",
    "LIMIT",
    "MAX_POINTS",
    "REFERENCE",
    "STYLE",
    "Chart",
    "FloatArray",
    "Series",
    "figure",
    "hide_unused",
    "joint_grid",
    "joint_names",
    "legend",
    "log_axis",
    "power_label",
    "require_matplotlib",
    "xlabel",
]

FloatArray = NDArray[np.float64]

#: Colours given to runs or methods in order (matplotlib's tab10), as "#rrggbb": figures and replays alike.
DEFAULT_COLORS: tuple[str, ...] = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)

#: Samples per drawn curve (a 10 s run at 1 kHz has 10,001).
MAX_POINTS = 2400
#: Width of a full-width figure [in] (at 96 px/in, about the page's text column).
WIDTH_IN = 10.0

STYLE = {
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
REFERENCE = {"color": "#222222", "linestyle": (0, (4, 2)), "linewidth": 1.0}
LIMIT = {"color": "#c0392b", "linestyle": ":", "linewidth": 1.0}


@dataclass
class Series:
    """One run in a figure: its label, its colour ("#rrggbb") and its result."""

    label: str
    color: str
    result: Result


@dataclass
class Chart:
    """A drawn figure with the title and caption that say what it shows."""

    figure: Any
    title: str
    caption: str


def require_matplotlib() -> Any:
    """matplotlib, or :class:`~fnftsm.errors.MissingDependencyError` naming the ``plot`` extra."""
    return require("matplotlib", "plot", "figures")


#: Figure margins [in]: left, right, bottom, top (room for the legend), and between panels.
_MARGIN = {"left": 0.8, "right": 0.2, "bottom": 0.5, "top": 0.62, "wspace": 0.75, "hspace": 0.62}


@contextlib.contextmanager
def figure(
    nrows: int, ncols: int, height: float, left: float | None = None, **kwargs: Any
) -> Iterator[tuple[Any, Any]]:
    """A figure of ``nrows`` x ``ncols`` panels in the house style: ``(fig, axes)``; draw inside the block.

    Fixed margins [in] instead of a layout engine (constrained layout doubles the drawing time).
    """
    mpl = require_matplotlib()
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    with mpl.rc_context(STYLE):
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


def power_label(value: float, _pos: Any = None) -> str:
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


def log_axis(ax: Any, axis: str = "y", linthresh: float | None = None) -> None:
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
    target.set_major_formatter(FuncFormatter(power_label))


def xlabel(ax: Any, label: str) -> None:
    """The x label, on the panels of the bottom row only (shared axes)."""
    spec = ax.get_subplotspec()
    if spec is None or spec.is_last_row():
        ax.set_xlabel(label)


def joint_grid(nv: int) -> tuple[int, int]:
    """Rows and columns of one panel per joint (at most three columns)."""
    ncols = min(nv, 3)
    return math.ceil(nv / ncols), ncols


def joint_names(result: Result) -> list[str]:
    """The joint names a result carries, else "joint 1", "joint 2", ..."""
    names = result.metadata.get("joint_names")
    if isinstance(names, list) and len(names) == result.nv:
        return [str(n) for n in names]
    return [f"joint {j + 1}" for j in range(result.nv)]


def legend(fig: Any, axes: Any) -> None:
    """One legend above the panels with every label once."""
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


def hide_unused(axes: Any, used: int) -> None:
    """Hide the panels past the first ``used``."""
    for ax in axes.flat[used:]:
        ax.set_visible(False)

"""The report's figures: the figure layer's charts (:mod:`fnftsm.figures`) as SVG inlined in the page.

matplotlib is imported when a figure is drawn; without it the report cannot be written
(:class:`~fnftsm.errors.MissingDependencyError` names the ``plot`` extra).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from typing import Any

from fnftsm.figures.base import STYLE, Chart, require_matplotlib

__all__ = ["Plot", "plot", "svg"]

_SIZE = re.compile(r'<svg([^>]*?)\swidth="([\d.]+)pt"\s+height="([\d.]+)pt"')


@dataclass
class Plot:
    """A drawn figure of the page."""

    key: str
    title: str
    caption: str
    svg: str


def svg(fig: Any, key: str) -> str:
    """``fig`` as SVG text that scales with the page (ids salted with ``key``: several figures per page)."""
    mpl = require_matplotlib()
    buf = io.StringIO()
    with mpl.rc_context({**STYLE, "svg.hashsalt": f"fnftsm-report-{key}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "fnftsm report (matplotlib)"})
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    # Scale with the page: the drawn size comes from the viewBox and the CSS width.
    return _SIZE.sub(r'<svg\1 class="figure" data-key="' + key + r'" data-width-pt="\2" data-height-pt="\3"', text, 1)


def plot(key: str, chart: Chart | None) -> Plot | None:
    """The page's figure of ``chart`` under ``key`` (None when the chart does not apply)."""
    if chart is None:
        return None
    return Plot(key, chart.title, chart.caption, svg(chart.figure, key))

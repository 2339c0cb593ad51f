"""HTML pieces of the report: numbers, tables, sections, the table of contents and the page itself.

The page is one self-contained file: its style sheet is inlined, figures are inline SVG, and the
only script is meshcat's, inside each embedded replay's ``<iframe srcdoc>``. Table cells that show
a number read from an input file carry it exactly (``data-value``) with where it came from
(``data-source`` file, ``data-key`` path in it), so a reader or a test can trace every figure.
"""

from __future__ import annotations

import html
import io
import json
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from fnftsm.figures.base import STYLE, Chart, require_matplotlib

__all__ = ["Cell", "Section", "figure", "fmt", "render_page", "svg", "table"]

_SVG_SIZE = re.compile(r'<svg([^>]*?)\swidth="([\d.]+)pt"\s+height="([\d.]+)pt"')


def esc(text: Any) -> str:
    """HTML-escaped text."""
    return html.escape(str(text), quote=True)


def fmt(x: Any, digits: int = 3, none: str = "–") -> str:
    """A number for a table: 3 significant digits, powers of ten as superscripts; None as ``none``."""
    if x is None:
        return none
    if isinstance(x, bool):
        return "yes" if x else "no"
    if not isinstance(x, (int, float)):
        return esc(x)
    if isinstance(x, int):
        return f"{x:,}".replace(",", "\u2009")
    if not math.isfinite(x):
        return "∞" if x > 0 else ("−∞" if x < 0 else "NaN")
    if x == 0:
        return "0"
    if 1e-2 <= abs(x) < 1e5:
        rounded = float(f"{x:.{digits}g}")
        decimals = max(0, digits - 1 - math.floor(math.log10(abs(rounded))))
        return f"{rounded:,.{decimals}f}".replace(",", "\u2009").replace("-", "−")
    mant, exp = f"{x:.{digits - 1}e}".split("e")
    return f"{mant.replace('-', '−')}·10<sup>{int(exp)}</sup>".replace("<sup>-", "<sup>−")


@dataclass
class Cell:
    """A table cell: shown HTML, and for a number from a file, its exact value and origin."""

    html: str
    value: Any = None
    source: str | None = None
    key: str | None = None
    cls: str = ""
    colspan: int = 1

    def render(self, tag: str = "td") -> str:
        """The cell as ``<td>`` (or ``<th>``)."""
        attrs = []
        if self.cls:
            attrs.append(f'class="{esc(self.cls)}"')
        if self.colspan > 1:
            attrs.append(f'colspan="{self.colspan}"')
        if self.source is not None:
            attrs.append(f'data-source="{esc(self.source)}"')
        if self.key is not None:
            attrs.append(f'data-key="{esc(self.key)}"')
        if self.value is not None:
            attrs.append(f'data-value="{esc(json.dumps(self.value))}"')
        return f"<{tag}{' ' if attrs else ''}{' '.join(attrs)}>{self.html}</{tag}>"


def num(x: Any, source: str | None = None, key: str | None = None, none: str = "–", cls: str = "num") -> Cell:
    """A numeric cell; the exact value and its origin go into data attributes."""
    value = x if isinstance(x, (int, float)) and not isinstance(x, bool) else None
    return Cell(fmt(x, none=none), value=value, source=source if value is not None else None, key=key, cls=cls)


def text(x: Any, cls: str = "") -> Cell:
    """A text cell (escaped)."""
    return Cell(esc(x), cls=cls)


def table(
    header: Sequence[Any],
    rows: Iterable[Sequence[Any]],
    *,
    caption: str = "",
    cls: str = "",
    table_id: str = "",
) -> str:
    """An HTML table; ``header`` is one row of cells or several rows (for grouped columns)."""
    head_rows: list[Sequence[Any]] = list(header) if header and isinstance(header[0], (list, tuple)) else [header]

    def cell(c: Cell | str, tag: str) -> str:
        return c.render(tag) if isinstance(c, Cell) else f"<{tag}>{esc(c)}</{tag}>"

    thead = "".join("<tr>" + "".join(cell(c, "th") for c in row) + "</tr>" for row in head_rows)
    body = "".join("<tr>" + "".join(cell(c, "td") for c in row) + "</tr>" for row in rows)
    cap = f'<div class="caption">{caption}</div>' if caption else ""
    attrs = (f' id="{esc(table_id)}"' if table_id else "") + (f' class="{esc(cls)}"' if cls else "")
    return f'<div class="table-wrap">{cap}<table{attrs}><thead>{thead}</thead><tbody>{body}</tbody></table></div>'


def key_values(items: Iterable[tuple[str, Any]], *, caption: str = "", cls: str = "kv") -> str:
    """A two-column table of settings; values that are lists or dicts are shown as compact JSON."""
    rows = []
    for k, v in items:
        if isinstance(v, (dict, list)):
            shown = Cell(f"<code>{esc(json.dumps(v, separators=(', ', ': ')))}</code>")
        elif isinstance(v, (int, float)):
            shown = num(v, cls="") if not isinstance(v, bool) else text("yes" if v else "no")
        else:
            shown = text("–" if v is None else v)
        rows.append([text(k, "key"), shown])
    return table([], rows, caption=caption, cls=cls)


@dataclass
class Section:
    """A section of the page: its anchor, title, level (2 or 3) and content; subsections follow it."""

    anchor: str
    title: str
    body: str
    level: int = 2
    children: list[Section] = field(default_factory=list)

    def render(self) -> str:
        """The section and its subsections."""
        tag = f"h{self.level}"
        link = f'<a class="anchor" href="#{esc(self.anchor)}" aria-label="link to this section">#</a>'
        inner = "".join(c.render() for c in self.children)
        return (
            f'<section id="{esc(self.anchor)}" class="level{self.level}"><{tag}>{esc(self.title)} {link}</{tag}>'
            f"{self.body}{inner}</section>"
        )


def svg(fig: Any, key: str) -> str:
    """``fig`` as SVG text that scales with the page (ids salted with ``key``: several figures per page)."""
    mpl = require_matplotlib()
    buf = io.StringIO()
    with mpl.rc_context({**STYLE, "svg.hashsalt": f"fnftsm-report-{key}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "fnftsm report (matplotlib)"})
    text = buf.getvalue()
    text = text[text.index("<svg") :]
    # Scale with the page: the drawn size comes from the viewBox and the CSS width.
    return _SVG_SIZE.sub(
        r'<svg\1 class="figure" data-key="' + key + r'" data-width-pt="\2" data-height-pt="\3"', text, 1
    )


def figure(key: str, chart: Chart | None) -> str:
    """A figure block of a chart of the figure layer: the inline SVG and its caption ("" for no chart)."""
    if chart is None:
        return ""
    return (
        f'<figure id="fig-{esc(key)}"><div class="svg-wrap">{svg(chart.figure, key)}</div>'
        f"<figcaption><b>{esc(chart.title)}.</b> {esc(chart.caption)}</figcaption></figure>"
    )


def callout(kind: str, title: str, body: str) -> str:
    """A highlighted box: ``kind`` is ``bad`` (diverged, failed), ``warn`` or ``info``."""
    return f'<div class="callout {esc(kind)}" role="note"><b>{esc(title)}</b> {body}</div>'


def badge(status: Any) -> str:
    """A coloured status label."""
    s = str(status or "unknown")
    kind = "ok" if s in {"complete", "COMPLETE"} else "bad"
    return f'<span class="badge {kind}">{esc(s)}</span>'


def toc(sections: Sequence[Section]) -> str:
    """The table of contents (two levels)."""
    items = []
    for s in sections:
        sub = "".join(f'<li><a href="#{esc(c.anchor)}">{esc(c.title)}</a></li>' for c in s.children)
        items.append(
            f'<li><a href="#{esc(s.anchor)}">{esc(s.title)}</a>' + (f"<ol>{sub}</ol>" if sub else "") + "</li>"
        )
    return f'<nav id="toc" aria-label="contents"><div class="toc-title">Contents</div><ol>{"".join(items)}</ol></nav>'


_CSS = """
:root { --fg: #1d232a; --muted: #5b6570; --line: #dde2e7; --bg: #ffffff; --soft: #f5f7f9; --accent: #1f5f99;
  --bad: #b3261e; --bad-bg: #fdecea; --ok: #1e7b34; --ok-bg: #e8f5ec; --warn-bg: #fff6e0; --info-bg: #eef4fb; }
* { box-sizing: border-box; }
html { scroll-behavior: smooth; }
body { margin: 0; color: var(--fg); background: var(--bg);
  font: 15px/1.55 -apple-system, "Segoe UI", system-ui, Roboto, "Helvetica Neue", Arial, "DejaVu Sans", sans-serif; }
.layout { display: grid; grid-template-columns: minmax(0, 1fr); grid-template-areas: "head" "toc" "main";
  max-width: 1180px; margin: 0 auto; padding: 0 24px 64px; }
.layout > header.top { grid-area: head; } .layout > #toc { grid-area: toc; } .layout > main { grid-area: main; }
@media (min-width: 1400px) {
  .layout { grid-template-columns: 230px minmax(0, 1fr); grid-template-areas: "toc head" "toc main";
  max-width: 1500px; column-gap: 40px; }
  #toc { position: sticky; top: 0; align-self: start; max-height: 100vh; overflow: auto; padding-top: 28px; } }
header.top { padding: 28px 0 0; }
header.top h1 { font-size: 28px; line-height: 1.2; margin: 0 0 6px; font-weight: 650; letter-spacing: -0.01em; }
header.top .sub { color: var(--muted); font-size: 14px; }
h2 { font-size: 22px; margin: 40px 0 10px; padding-top: 8px; border-top: 1px solid var(--line); font-weight: 630; }
h3 { font-size: 17px; margin: 28px 0 8px; font-weight: 620; }
a { color: var(--accent); }
a.anchor { color: var(--line); text-decoration: none; font-weight: 400; margin-left: 4px; }
h2:hover a.anchor, h3:hover a.anchor { color: var(--muted); }
p { margin: 8px 0; max-width: 80ch; }
sup { line-height: 0; font-size: 0.72em; }
main > section:first-child > h2 { border-top: 0; margin-top: 16px; }
code { font: 12.5px/1.4 ui-monospace, "SFMono-Regular", Menlo, Consolas, "DejaVu Sans Mono", monospace;
  background: var(--soft); padding: 1px 4px; border-radius: 3px; word-break: break-word; }
#toc { font-size: 14px; padding: 16px 0; }
#toc .toc-title { font-weight: 650; text-transform: uppercase; font-size: 12px; letter-spacing: 0.06em;
  color: var(--muted); margin-bottom: 6px; }
#toc ol { margin: 0; padding-left: 18px; } #toc ol ol { padding-left: 16px; font-size: 13px; }
#toc li { margin: 3px 0; } #toc a { text-decoration: none; } #toc a:hover { text-decoration: underline; }
.table-wrap { overflow-x: auto; margin: 10px 0 16px; }
table { border-collapse: collapse; font-size: 13.5px; font-variant-numeric: tabular-nums; }
.caption { color: var(--muted); font-size: 13px; padding: 0 0 6px; max-width: 95ch; }
th, td { padding: 5px 10px; border-bottom: 1px solid var(--line); vertical-align: top; text-align: left; }
thead th { background: var(--soft); font-weight: 620; border-bottom: 2px solid #c9d0d7; white-space: nowrap; }
thead tr:first-child th[colspan] { text-align: center; border-bottom: 1px solid var(--line); }
td.num, th.num { text-align: right; white-space: nowrap; }
td.key { color: var(--muted); white-space: nowrap; }
td.name { white-space: nowrap; }
td.ratio { color: var(--muted); }
td.paper { color: var(--muted); }
tbody tr:hover { background: #fafbfc; }
table.kv td { border-bottom: 1px solid #eef1f4; }
.swatch { display: inline-block; width: 10px; height: 10px; border-radius: 2px; margin-right: 6px; vertical-align: 0; }
.badge { display: inline-block; padding: 0 8px; border-radius: 10px; font-size: 12px; font-weight: 600; }
.badge.ok { color: var(--ok); background: var(--ok-bg); } .badge.bad { color: var(--bad); background: var(--bad-bg); }
td.bad { color: var(--bad); font-weight: 600; }
.callout { margin: 12px 0; padding: 10px 14px; border-radius: 6px; border-left: 4px solid; font-size: 14px; }
.callout.bad { background: var(--bad-bg); border-color: var(--bad); }
.callout.warn { background: var(--warn-bg); border-color: #d39b00; }
.callout.info { background: var(--info-bg); border-color: var(--accent); }
figure { margin: 18px 0 26px; }
.svg-wrap svg.figure { width: 100%; height: auto; display: block; }
figcaption { color: var(--muted); font-size: 13.5px; margin-top: 4px; max-width: 95ch; }
.replay { border: 1px solid var(--line); border-radius: 6px; overflow: hidden; background: #f0f2f4; }
.replay iframe { width: 100%; height: 540px; border: 0; display: block; }
.legend { display: flex; flex-wrap: wrap; gap: 4px 18px; font-size: 13.5px; margin: 6px 0; }
.grid2 { display: grid; grid-template-columns: repeat(auto-fit, minmax(380px, 1fr)); gap: 0 28px; }
details { margin: 10px 0; } summary { cursor: pointer; color: var(--accent); font-size: 14px; }
p.note { color: var(--muted); font-size: 13px; margin-top: 6px; }
footer { margin-top: 48px; color: var(--muted); font-size: 12.5px; border-top: 1px solid var(--line);
  padding-top: 10px; }
@media print { #toc { display: none; } .replay { display: none; } .layout { display: block; } }
"""


def render_page(title: str, subtitle: str, sections: Sequence[Section], generator: str, footer: str) -> str:
    """The whole page."""
    body = "".join(s.render() for s in sections)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="{esc(generator)}">'
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>"
        f'<div class="layout"><header class="top"><h1>{esc(title)}</h1><div class="sub">{subtitle}</div></header>'
        f"{toc(sections)}<main>{body}<footer>{footer}</footer></main></div></body></html>\n"
    )

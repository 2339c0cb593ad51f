"""Assemble the report: one section per input, the replays, provenance, the size guard, one atomic write.

:func:`write_report` is the library function behind ``python -m fnftsm report``;
:func:`report_directory` writes ``DIR/report.html`` for a directory a command has just filled
(``examples/two_link.py --out DIR``, ``tune``, ``compare``). The sections are built in
:mod:`fnftsm.report.runs` (runs, the paper case) and :mod:`fnftsm.report.studies` (studies, tuning,
comparisons) from the shared :mod:`fnftsm.report.context`.
"""

from __future__ import annotations

import html
import math
import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fnftsm._io import atomic_group, check_writable, read_input
from fnftsm._validation import html_target, size_limits
from fnftsm.errors import FnftsmError, InputFileError, ParameterError, ReportSizeWarning
from fnftsm.figures.base import require_matplotlib
from fnftsm.report.context import (
    _PLACEHOLDER,
    _Context,
    _Replay,
)
from fnftsm.report.page import Cell, Section, callout, esc, key_values, num, table, text
from fnftsm.report.provenance import environment
from fnftsm.report.runs import _paper_section, _run_section
from fnftsm.report.sources import (
    PaperSource,
    RunSource,
    Source,
    TuneSource,
    load_sources,
)
from fnftsm.report.studies import _compare_section, _study_section, _tune_section

__all__ = ["DEFAULT_HARD_MAX_BYTES", "DEFAULT_MAX_BYTES", "REPLAY_MODES", "report_directory", "write_report"]

#: Soft size limit of a report [bytes]: a replay that would take the page past it is written beside
#: the page and linked instead of embedded.
DEFAULT_MAX_BYTES = 24 * 2**20
#: Hard size limit [bytes]: a page larger than this even with every replay linked is refused.
DEFAULT_HARD_MAX_BYTES = 96 * 2**20
#: What to do with replays: embed them when they fit (``auto``), always link them, or leave them out.
REPLAY_MODES = ("auto", "link", "none")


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
            return read_input(item.file, "replay page", limit=DEFAULT_HARD_MAX_BYTES)
        except InputFileError as exc:
            return str(exc)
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
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise ParameterError(f"fps = {fps!r} must be a finite number > 0")
    max_bytes, hard_max_bytes = size_limits(max_bytes, hard_max_bytes)
    target = Path(out)
    if target.is_dir() or str(out).endswith(("/", os.sep)):  # DIR/ names a directory, made if missing
        target = target / "report.html"
    target = html_target(target)
    inputs = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not inputs:
        raise ParameterError("no input given; pass at least one output directory of an fnftsm command")
    sources = load_sources(inputs, exclude=[target])  # bad input fails before anything is created
    require_matplotlib()  # and so do a missing matplotlib and an unwritable output, before the work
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

"""Every Python block of the README and the docs runs as shown.

The blocks of a page run in order in one namespace (a page builds on its earlier blocks), in a fresh
process and an empty folder, so a block that needs a file must make it. A block that cannot run as shown
(a fragment, a placeholder path, a Dask scheduler, an interactive prompt) is preceded by the line
``<!-- snippet: skip, REASON -->``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
SKIP = re.compile(r"<!-- snippet: skip, (.+?) -->\n$")
#: The runner: the blocks under ``if __name__ == "__main__"``, so that process pools that spawn can import it.
RUNNER = """
import json, sys
BLOCKS = json.loads(sys.argv[1])
if __name__ == "__main__":
    namespace = {"__name__": "__snippets__"}
    for name, code in BLOCKS:
        exec(compile(code, name, "exec"), namespace)
"""


def blocks(page: Path) -> list[tuple[str, str, str | None]]:
    """(name, code, skip reason or None) of each Python block of a page."""
    text = page.read_text(encoding="utf-8")
    out = []
    for m in BLOCK.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        skip = SKIP.search(text[: m.start()][-200:])
        out.append((f"{page.relative_to(ROOT)}:{line}", m.group(1), skip.group(1) if skip else None))
    return out


RUNNABLE = [p for p in PAGES if any(skip is None for _, _, skip in blocks(p))]


@pytest.mark.slow
@pytest.mark.parametrize("page", RUNNABLE, ids=[p.name for p in RUNNABLE])
def test_the_python_blocks_of_a_page_run(page: Path, tmp_path: Path) -> None:
    import json

    code = [(name, text) for name, text, skip in blocks(page) if skip is None]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)}
    env["MPLBACKEND"] = "Agg"
    (tmp_path / "run_snippets.py").write_text(RUNNER)
    proc = subprocess.run(
        [sys.executable, "run_snippets.py", json.dumps(code)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, f"{page.name}: {proc.stderr[-3000:]}"


def test_skipped_blocks_say_why_and_are_few() -> None:
    """A skip marker stands right before a block and names its reason; most blocks run."""
    found = [(name, skip) for page in PAGES for name, _, skip in blocks(page)]
    skipped = [(name, why) for name, why in found if why is not None]
    assert all(len(why) > 10 for _, why in skipped), skipped
    assert len(skipped) <= len(found) // 2, skipped
    markers = sum(page.read_text(encoding="utf-8").count("<!-- snippet: skip") for page in PAGES)
    assert markers == len(skipped), "a skip marker that does not stand right before a ```python block"

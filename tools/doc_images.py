"""Screenshots of the docs: ``python tools/doc_images.py report`` writes ``docs/img/report_paper.png``.

``report``: runs ``examples/two_link.py --out DIR`` (the paper case, as the README's second line with
``--out``) in a scratch directory and photographs the top of ``DIR/report.html`` in headless Chromium
(1280 x 800 CSS pixels). The replay screenshot ``docs/img/replay_two_link.png`` is taken by the browser
test: ``FNFTSM_WRITE_DOC_IMAGES=1 python -m pytest tests/test_replay.py -k test_browser_two_link_replay``.
Record either with ``tools/claims.py figure`` so that the docs can show it (see docs/develop.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]


def report(target: Path) -> Path:
    """Run the paper case with ``--out`` and photograph its report page."""
    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp(prefix="fnftsm-doc-image-"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    subprocess.run(
        [sys.executable, str(ROOT / "examples" / "two_link.py"), "--out", str(work / "paper")], env=env, check=True
    )
    page_path = work / "paper" / "report.html"
    executable = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(page_path.as_uri())
            page.wait_for_timeout(500)
            target.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(target))
        finally:
            browser.close()
    return target


def main(argv: list[str] | None = None) -> int:
    """``report``: write docs/img/report_paper.png."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("image", choices=["report"])
    args = p.parse_args(argv)
    print(f"wrote {report(ROOT / 'docs' / 'img' / 'report_paper.png')}")
    return 0 if args.image else 1


if __name__ == "__main__":
    sys.exit(main())

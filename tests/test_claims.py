"""Every number the README and the docs quote with a command is what that command gave (tools/claims.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def claims() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fnftsm_claims", ROOT / "tools" / "claims.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


RECORD = {
    "t": {
        "command": "python -m fnftsm tune --robot ur5 --trials 40 --out out/tune",
        "quoted": {"default_rmse": "2.0e-3", "tuned_rmse": "8.3e-5"},
        "figures": {},
    }
}
BLOCK = """<!-- claim: t -->
```bash
python -m fnftsm tune --robot ur5 \\
    --trials 40 --out out/tune
```
From 2.0e-3 rad to 8.3e-5 rad.
<!-- /claim -->
"""


def test_every_claim_of_the_readme_and_the_docs_holds() -> None:
    """Each claim block shows its recorded command and exactly its recorded numbers; the README none outside."""
    assert claims().check(ROOT) == []


def test_the_readme_has_its_claims() -> None:
    """The README's Table 1 ratios and its tune sentence are claim blocks with records (not loose numbers)."""
    c = claims()
    text = (ROOT / "README.md").read_text()
    records = c.load()
    for claim in ("readme-table1", "readme-tune-ur5"):
        assert f"<!-- claim: {claim} -->" in text and claim in records


def test_the_check_finds_a_number_its_command_did_not_give() -> None:
    """A stale number, a changed command, a missing number and a loose README number are each reported."""
    c = claims()
    assert c.check_text("x.md", BLOCK, RECORD, ROOT) == []
    stale = BLOCK.replace("8.3e-5", "5.3e-5")
    assert c.check_text("x.md", stale, RECORD, ROOT) == [
        "x.md: claim 't' quotes 5.3e-5, which its command did not give",
        "x.md: claim 't' leaves out the measured 8.3e-5",
    ]
    other = BLOCK.replace("--trials 40", "--trials 12")
    assert "shows the command" in c.check_text("x.md", other, RECORD, ROOT)[0]
    loose = BLOCK + "\nTuning gives 5.3e-5 rad.\n"
    assert c.check_text("README.md", loose, RECORD, ROOT, readme=True) == [
        "README.md: 5.3e-5 is quoted outside a claim block (wrap it with its command)"
    ]
    assert "has no record" in c.check_text("x.md", BLOCK, {}, ROOT)[0]


def test_a_figure_in_a_claim_is_the_recorded_file(tmp_path: Path) -> None:
    """A figure shown in a claim must be listed in the record with the SHA-256 of the committed file."""
    import hashlib

    c = claims()
    (tmp_path / "img").mkdir()
    (tmp_path / "img" / "history.png").write_bytes(b"png")
    block = BLOCK.replace("<!-- /claim -->", "![history](img/history.png)\n<!-- /claim -->")
    assert "does not list" in c.check_text("x.md", block, RECORD, tmp_path)[0]
    record = {"t": {**RECORD["t"], "figures": {"history.png": hashlib.sha256(b"png").hexdigest()}}}
    assert c.check_text("x.md", block, record, tmp_path) == []
    (tmp_path / "img" / "history.png").write_bytes(b"other")
    assert "is not the figure" in c.check_text("x.md", block, record, tmp_path)[0]


def test_a_figure_without_its_command_is_reported() -> None:
    """An image shown outside a claim block is a problem, unless the explicit PENDING list names it with a reason."""
    c = claims()
    assert c.check_text("x.md", "![a plot](img/new.png)\n", {}, ROOT) == [
        "x.md: img/new.png is shown without the command that made it (wrap it in a claim block)"
    ]
    pending = next(iter(c.PENDING))
    assert c.check_text("x.md", f"![a plot]({pending})\n", {}, ROOT) == []
    assert all(why for why in c.PENDING.values())

"""examples/two_link_sensitivity.py: the --quick grid runs and writes a well-formed table1_sensitivity.json."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("method1", "method2", "method3")


def test_quick_sensitivity_json(tmp_path):
    """`--quick --out DIR` exits 0; each setting has 12 entries, ratios, ranking; the default ranking holds."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "two_link_sensitivity.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    doc = json.loads((tmp_path / "table1_sensitivity.json").read_text())
    for key in ("paper", "default_setting", "default", "sweeps", "search", "n_simulations", "total_time_s"):
        assert key in doc
    records = [doc["default"]] + [rec for recs in doc["sweeps"].values() for rec in recs]
    assert len(records) >= 3
    for rec in records:
        for m in METHODS:
            for key in ("first_reach_s", "settling_s", "rmse_after_2s_rad"):
                assert len(rec["methods"][m][key]) == 2
            for key in ("first_reach_s", "rmse_after_2s_rad"):
                assert len(rec["ratio_to_paper"][m][key]) == 2
        assert 0 <= rec["n_within_30pct"] <= 12
        assert len(rec["within_30pct"]) + len(rec["off_30pct_ratio"]) == 12
        assert set(rec["ranking_rows"]) == {
            "first_reach_s[0]",
            "first_reach_s[1]",
            "rmse_after_2s_rad[0]",
            "rmse_after_2s_rad[1]",
        }
    default = doc["default"]
    assert default["setting"] == doc["default_setting"]
    assert default["ranking_holds"], default["ranking_rows"]
    ratio = default["ratio_to_paper"]["method1"]["first_reach_s"][0]
    expected = default["methods"]["method1"]["first_reach_s"][0] / doc["paper"]["method1"]["first_reach_s"][0]
    assert ratio == pytest.approx(expected, abs=1e-4)  # ratios are stored to 4 decimals

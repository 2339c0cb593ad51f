"""The one progress report (fnftsm._progress) behind simulate, studies and tuning, without tqdm."""

import sys

import pytest

import fnftsm
from fnftsm._progress import Progress


@pytest.fixture
def no_tqdm(monkeypatch):
    monkeypatch.setitem(sys.modules, "tqdm", None)  # `import tqdm` raises ImportError


def test_plain_lines_once_per_tenth_reached(no_tqdm, capsys):
    """Without tqdm: one line per update that reaches a new tenth, the last tenth reached, counted from `initial`."""
    bar = Progress(7, True, "study", "case")
    for _ in range(7):
        bar.update()
    bar.close()
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "study: 10 % (1/7 cases)",
        "study: 20 % (2/7 cases)",
        "study: 40 % (3/7 cases)",
        "study: 50 % (4/7 cases)",
        "study: 70 % (5/7 cases)",
        "study: 80 % (6/7 cases)",
        "study: 100 % (7/7 cases)",
    ]
    resumed = Progress(20, True, "tune", "trial", initial=5)  # 25 % done before: the first line is 30 %
    resumed.update()
    assert capsys.readouterr().out == "tune: 30 % (6/20 trials)\n"
    Progress(0, True, "empty", "case").update(0)
    off = Progress(10, False, "off", "case")
    off.update(10)
    assert capsys.readouterr().out == ""


def test_simulate_reports_progress_of_its_steps(no_tqdm, capsys):
    """simulate(progress=True) counts its control steps through the same report."""
    from fnftsm.control import method1
    from fnftsm.reference import PaperReference

    robot = fnftsm.load_robot("two_link")
    fnftsm.simulate(robot, method1(robot, 1e-3), PaperReference(), duration=2.0, progress=True)
    lines = capsys.readouterr().out.splitlines()
    # checked every 500 steps, and at the end with the steps logged (2001 samples of 1 ms)
    assert lines == [
        "simulate method1: 20 % (500/2001 steps)",
        "simulate method1: 40 % (1000/2001 steps)",
        "simulate method1: 70 % (1500/2001 steps)",
        "simulate method1: 100 % (2001/2001 steps)",
    ]
    fnftsm.simulate(robot, method1(robot), PaperReference(), duration=0.2, mode="continuous", progress=True)
    assert capsys.readouterr().out.splitlines()[-1] == "simulate method1 (continuous): 100 %"

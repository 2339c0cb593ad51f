"""Atomic writes: the target is either the old complete file or the new one."""

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fnftsm._io import atomic_group, atomic_open, atomic_path, atomic_write, atomic_write_json, check_writable
from fnftsm.errors import OutputError


def _parts(d):
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".part"))


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    """A completed write replaces the target and leaves no temporary file."""
    target = tmp_path / "a.json"
    atomic_write(target, "old")
    atomic_write_json(target, {"x": 1})
    assert target.read_text() == '{\n  "x": 1\n}\n'
    assert _parts(tmp_path) == []


def test_failure_inside_block_keeps_old_file(tmp_path):
    """An exception (KeyboardInterrupt included) mid-write keeps the old file and removes the temporary."""
    target = tmp_path / "run.bin"
    atomic_write(target, b"good")
    for exc in (RuntimeError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), atomic_open(target) as fh:
            fh.write(b"half")
            raise exc
        assert target.read_bytes() == b"good"
        assert _parts(tmp_path) == []


def test_atomic_path_for_path_writers(tmp_path):
    """atomic_path hands a temporary path to a library that writes by path."""
    target = tmp_path / "x.txt"
    with atomic_path(target) as tmp:
        tmp.write_text("new")
        assert not target.exists()
    assert target.read_text() == "new"


def test_group_is_all_or_nothing(tmp_path):
    """A group of files lands together or not at all."""
    atomic_write(tmp_path / "a", "old a")
    atomic_write(tmp_path / "b", "old b")
    with pytest.raises(RuntimeError), atomic_group(tmp_path) as g:
        g.write("a", "new a")
        raise RuntimeError("interrupted before b")
    assert (tmp_path / "a").read_text() == "old a"
    assert _parts(tmp_path) == []
    with atomic_group(tmp_path) as g:
        g.write("a", "new a")
        g.write_json("b", [1])
    assert (tmp_path / "a").read_text() == "new a"
    assert (tmp_path / "b").read_text() == "[\n  1\n]\n"


def test_nan_refused_in_json(tmp_path):
    """Strict JSON: NaN is refused instead of writing a file other tools cannot read."""
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "n.json", {"x": float("nan")})
    assert list(tmp_path.iterdir()) == []


def test_uncreatable_directory_names_it(tmp_path):
    """A directory that cannot be created (its parent is a file) is reported before any work, naming it."""
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="file"):
        check_writable(tmp_path / "file" / "out")
    with pytest.raises(OutputError, match="cannot be created"):
        atomic_write(tmp_path / "file" / "x.json", "{}")


def test_unwritable_location_is_reported_once(tmp_path):
    """A temporary that cannot be opened gives one OutputError naming the directory, not one wrapped in another."""
    with pytest.raises(OutputError) as info:
        atomic_write("/proc/sys/fnftsm-test.json", "{}")  # /proc/sys takes no new files, even from root
    assert info.value.path == "/proc/sys" and "is not writable" in str(info.value)
    assert str(info.value).count("output ") == 1, str(info.value)


def test_check_writable_refuses_a_file(tmp_path):
    """An output 'directory' that is a file is refused with the fix."""
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(OutputError, match="not a directory"):
        check_writable(f)


def test_stale_temporary_of_a_killed_process_is_removed(tmp_path):
    """A temporary left by a SIGKILLed writer is cleaned by the next write to the same target."""
    target = tmp_path / "big.bin"
    code = textwrap.dedent(
        f"""
        import os, signal, sys
        from fnftsm._io import atomic_open
        with atomic_open({str(target)!r}) as fh:
            fh.write(b"x" * 1000)
            fh.flush()
            print("ready", flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert len(_parts(tmp_path)) == 1
    atomic_write(target, b"fresh")
    assert _parts(tmp_path) == []
    assert target.read_bytes() == b"fresh"


def test_benchmarks_write_results_only_when_told() -> None:
    """No benchmark script defaults its --out into benchmarks/results (running one dirtied a tracked file)."""
    import ast

    root = Path(__file__).resolve().parents[1] / "benchmarks"
    for script in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(script.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument":
                if node.args and isinstance(node.args[0], ast.Constant) and node.args[0].value == "--out":
                    default = next((k.value for k in node.keywords if k.arg == "default"), None)
                    assert default is None or (isinstance(default, ast.Constant) and default.value is None), script

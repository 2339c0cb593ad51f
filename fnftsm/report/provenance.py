"""Where a report comes from: package versions, the git commit, the command line, the date and the machine."""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

from fnftsm.result import package_versions

__all__ = ["command_line", "environment", "git_commit"]


def git_commit(directory: Path | None = None) -> dict[str, Any] | None:
    """The commit of the fnftsm checkout this code runs from, or None when it is not a git checkout.

    Returns:
        ``{"commit": "<40 hex>", "dirty": bool}`` (dirty: tracked files differ from the commit).
    """
    root = Path(__file__).resolve().parents[2] if directory is None else directory
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head, "dirty": bool(status)} if head else None


def command_line(argv: list[str] | None = None) -> str:
    """The command line of this process as a user would type it (``python -m fnftsm ...`` for the CLI)."""
    args = list(sys.argv if argv is None else argv)
    if not args:
        return "python"
    first = Path(args[0])
    if first.name == "__main__.py" and first.parent.name == "fnftsm":
        head = "python -m fnftsm"
    elif args[0] == "-c":
        head = "python -c ..."
    else:
        head = "python " + shlex.quote(os.path.relpath(first) if first.is_absolute() else args[0])
    return " ".join([head, *(shlex.quote(a) for a in args[1:])])


def environment(argv: list[str] | None = None) -> dict[str, Any]:
    """Versions, git commit, command line, date (UTC) and machine of the process writing the report."""
    versions: dict[str, Any] = dict(package_versions())
    for extra in ("matplotlib", "meshcat"):
        try:
            import importlib.metadata

            versions[extra] = importlib.metadata.version(extra)
        except importlib.metadata.PackageNotFoundError:
            versions[extra] = None
    return {
        "versions": versions,
        "git": git_commit(),
        "command": command_line(argv),
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "machine": {
            "host": socket.gethostname(),
            "platform": platform.platform(),
            "processor": platform.machine(),
            "cpus": os.cpu_count(),
            "python": f"{platform.python_implementation()} {platform.python_version()}",
        },
    }

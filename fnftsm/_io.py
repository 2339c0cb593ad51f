"""Atomic file writing and bounded reading: every file fnftsm writes, and every user file it reads, goes through here.

A write lands in a temporary file next to its target (same directory, so the final rename
stays on one file system), is flushed and fsynced, then renamed over the target. On any
exception, ``KeyboardInterrupt`` included, the temporary file is removed and the target is
left as it was: a reader sees either the old complete file or the new complete file.

:func:`atomic_group` extends this to several files that belong together (a run's ``run.npz``
and ``metrics.json``): all of them are staged first and renamed together at the end, with
SIGINT and SIGTERM held off during the renames, so an interrupt never leaves a mix of old
and new files.

Temporary files are named ``.<target name>.<pid>.<random>.part``. A temporary left behind by a
process that was killed with SIGKILL (which nothing can catch) is removed by the next write
to the same target once its process is gone.

Reading: :func:`open_input` and :func:`read_input` open a path the user gave (a URDF, a scenario, a
``best.json``, a saved run, a report's inputs) only when it is a regular file, symlinks followed, and
of at most a stated number of bytes (:data:`MAX_TEXT_BYTES` for text, the caller's limit otherwise). A
FIFO, a device such as ``/dev/zero`` or a symlink to one is refused in one line instead of blocking
forever or filling the memory. The file is opened non-blocking first and checked with ``fstat`` on the
open descriptor, so a FIFO swapped in after a check cannot block the read.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import secrets
import signal
import stat
import tempfile
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from fnftsm.errors import InputFileError, OutputError, ParameterError

__all__ = [
    "append_line",
    "atomic_group",
    "atomic_open",
    "atomic_path",
    "atomic_write",
    "atomic_write_json",
    "check_writable",
    "confined",
    "jsonable",
    "open_input",
    "output_errors",
    "pid_alive",
    "read_input",
    "read_input_text",
    "safe_name",
]

_SUFFIX = ".part"

#: Largest text input read from a user path: scenarios, parameter files, ``metrics.json``,
#: ``best.json``, ``trials.csv``, study files and journals [bytes] (64 MiB; fnftsm writes these at
#: a few kB to a few MB).
MAX_TEXT_BYTES = 64 * 2**20

_KINDS = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a directory"),
)


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _mib(n: float) -> str:
    return f"{n / 2**20:.4g} MiB"


def open_input(
    path: str | os.PathLike[str],
    what: str = "file",
    *,
    limit: float = MAX_TEXT_BYTES,
    too_large: str = "pass the file fnftsm wrote, or split it",
) -> IO[bytes]:
    """Open a user-given file for binary reading when it is a regular file of at most ``limit`` bytes.

    Symlinks are followed and the target is checked. A missing or unreadable file raises the
    ``OSError`` of ``open`` (callers name it their way).

    Args:
        path: the file.
        what: what the file is, for the message ("URDF", "scenario file").
        limit: largest size accepted [bytes].
        too_large: the fix named when the file is larger than ``limit``.

    Raises:
        InputFileError: the path is a FIFO, a device, a socket or a directory (or a symlink to one), or
            holds more than ``limit`` bytes.
    """
    name = os.fspath(path)
    fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            link = " (through a symlink)" if os.path.islink(name) else ""
            raise InputFileError(
                name,
                f"is {_kind(info.st_mode)}{link}; fnftsm reads a {what} only from a regular file",
                "pass the file itself",
            )
        if info.st_size > limit:
            raise InputFileError(
                name,
                f"holds {_mib(info.st_size)}, more than the {_mib(limit)} fnftsm reads for a {what}",
                too_large,
            )
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input(
    path: str | os.PathLike[str],
    what: str = "file",
    *,
    limit: float = MAX_TEXT_BYTES,
    too_large: str = "pass the file fnftsm wrote, or split it",
) -> bytes:
    """The bytes of a user-given regular file of at most ``limit`` bytes (see :func:`open_input`).

    The file is read to its end in blocks and refused as soon as it passes ``limit`` (a file that
    grows while it is read), so no more than ``limit`` plus one block is ever held.
    """
    chunks: list[bytes] = []
    total = 0
    with open_input(path, what, limit=limit, too_large=too_large) as fh:
        while block := fh.read(1 << 20):
            total += len(block)
            if total > limit:
                raise InputFileError(
                    os.fspath(path),
                    f"grew past the {_mib(limit)} fnftsm reads for a {what} while it was read",
                    "pass a finished file",
                )
            chunks.append(block)
    return b"".join(chunks)


def read_input_text(path: str | os.PathLike[str], what: str = "file", *, limit: float = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a user-given regular file (see :func:`read_input`); ``UnicodeDecodeError`` if not UTF-8."""
    return read_input(path, what, limit=limit).decode("utf-8")


def _temp_name(target: Path) -> Path:
    return target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}{_SUFFIX}")


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a pid <= 0 names none): stale temporaries, study locks."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale(target: Path) -> None:
    """Remove temporaries of ``target`` left by processes that no longer exist."""
    try:
        entries = list(target.parent.glob(f".{target.name}.*{_SUFFIX}"))
    except OSError:
        return
    for entry in entries:
        parts = entry.name[len(target.name) + 2 : -len(_SUFFIX)].split(".")
        if len(parts) != 2 or not parts[0].isdigit():
            continue
        pid = int(parts[0])
        if pid != os.getpid() and not pid_alive(pid):
            with contextlib.suppress(OSError):
                entry.unlink()


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _prepare(path: str | os.PathLike[str]) -> Path:
    target = Path(path)
    if target.is_dir():
        raise OutputError(target, "is a directory", "give a file name inside it")
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(parent, f"cannot be created ({exc.strerror or exc})", "choose a writable location") from exc
    _remove_stale(target)
    return target


def _unlink_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write ``path`` through; rename it over ``path`` on success.

    For libraries that write to a path themselves (``numpy.savez``, ``Figure.savefig``). The
    file written to the temporary path is fsynced and renamed over the target when the block
    ends without an exception; otherwise it is removed and the target is untouched.

    Raises:
        OutputError: the target's directory cannot be created or written.
    """
    target = _prepare(path)
    tmp = _temp_name(target)
    try:
        yield tmp
        if not tmp.exists():
            raise OutputError(target, "was not written by the block", "write to the yielded temporary path")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        _unlink_quietly(tmp)
        raise
    _fsync_dir(target.parent)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb", encoding: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary file for writing that replaces ``path`` when the block ends cleanly.

    Args:
        path: the target file.
        mode: ``"wb"`` or ``"w"`` (text, UTF-8 unless ``encoding`` says otherwise).
        encoding: text encoding for mode ``"w"``.
    """
    if mode not in {"w", "wb"}:
        raise ParameterError(f"mode = {mode!r}: atomic_open writes whole files, use 'w' or 'wb'")
    with atomic_path(path) as tmp:
        try:
            fh: IO[Any] = open(tmp, mode, encoding=(encoding or "utf-8") if mode == "w" else None)
        except OSError as exc:
            raise OutputError(
                tmp.parent, f"is not writable ({exc.strerror or exc})", "choose a writable location"
            ) from exc
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


@contextlib.contextmanager
def output_errors(
    target: str | os.PathLike[str],
    doing: str = "could not be written",
    fix: str = "free disk space or choose another location",
) -> Iterator[None]:
    """Turn an ``OSError`` raised inside into an :class:`~fnftsm.errors.OutputError` naming ``target``.

    An ``OutputError`` passes unchanged, so the first, most precise message is the one users read.
    """
    try:
        yield
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(Path(target), f"{doing} ({exc.strerror or exc})", fix) from exc


def atomic_write(path: str | os.PathLike[str], data: bytes | str, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text encoded with ``encoding``) to ``path`` atomically; return the path."""
    raw = data.encode(encoding) if isinstance(data, str) else data
    with output_errors(path), atomic_open(path, "wb") as fh:
        fh.write(raw)
    return Path(path)


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2, **kwargs: Any) -> Path:
    """Serialize ``obj`` to JSON (strict: NaN and inf are refused) and write it atomically."""
    kwargs.setdefault("allow_nan", False)
    text = json.dumps(obj, indent=indent, **kwargs)
    return atomic_write(path, text + "\n")


def jsonable(x: Any, *, strict: bool = False) -> Any:
    """A JSON-friendly copy of ``x``; with ``strict``, NaN and inf become None (null in strict JSON).

    Dataclasses and mappings become dicts, tuples and sets lists, numpy values and paths Python ones.
    """
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable(dataclasses.asdict(x), strict=strict)
    if isinstance(x, Mapping):
        return {str(k): jsonable(v, strict=strict) for k, v in x.items()}
    if isinstance(x, list | tuple | set | frozenset):
        return [jsonable(v, strict=strict) for v in x]
    if hasattr(x, "tolist"):  # numpy arrays and scalars
        return jsonable(x.tolist(), strict=strict)
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    if strict and isinstance(x, float) and not math.isfinite(x):
        return None
    return x


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_name(text: str, *, limit: int = 64) -> str:
    """A file name made from a user string (a robot name or URDF path, a method): one path component.

    A path keeps its file name without the suffix (``../victim.urdf`` -> ``victim``); characters other
    than letters, digits, ``.``, ``_`` and ``-`` become ``_``; leading dots are dropped (no ``..``, no
    hidden files); the result is at most ``limit`` characters. When the result differs from ``text``, a
    short hash of ``text`` is appended, so two different strings never share a name
    (``a/arm.urdf`` -> ``arm-3f2a1c``, ``b/arm.urdf`` -> ``arm-9e0d47``).
    """
    base = Path(text).stem if ("/" in text or "\\" in text or text.lower().endswith((".urdf", ".xml"))) else text
    name = _UNSAFE.sub("_", base).lstrip(".")[:limit] or "_"
    if name != text:
        name = f"{name}-{hashlib.sha1(text.encode('utf-8', 'surrogatepass')).hexdigest()[:6]}"
    return name


def confined(directory: str | os.PathLike[str], *names: str) -> Path:
    """``directory / name / ...``, each name made safe (:func:`safe_name`), checked to stay inside ``directory``.

    Raises:
        OutputError: the resolved path leaves ``directory`` (a symlink inside it pointing elsewhere).
    """
    root = Path(directory)
    path = root.joinpath(*(safe_name(n) for n in names))
    base, target = root.resolve(), path.resolve()
    if not target.is_relative_to(base):
        raise OutputError(
            path, f"resolves to {str(target)!r}, outside the output directory {str(base)!r}", "remove the symlink"
        )
    return path


def check_writable(directory: str | os.PathLike[str]) -> Path:
    """Create ``directory`` if needed and check that files can be written in it, before any work is done.

    Raises:
        OutputError: naming the directory, the reason and the fix.
    """
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise OutputError(d, "exists and is not a directory", "give a directory path for the outputs")
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".fnftsm-write-check.", suffix=_SUFFIX):
            pass
    except OSError as exc:
        raise OutputError(d, f"is not writable ({exc.strerror or exc})", "choose a writable output directory") from exc
    return d


class _Group:
    """Files staged by :func:`atomic_group`, renamed together at its end."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.staged: list[tuple[Path, Path]] = []

    def path(self, name: str) -> Path:
        """A temporary path for the file ``name`` of the group (write it completely)."""
        target = _prepare(self.directory / name)
        if any(t == target for t, _ in self.staged):
            raise ParameterError(f"{name!r} is staged twice in this group; stage each file once")
        tmp = _temp_name(target)
        self.staged.append((target, tmp))
        return tmp

    @contextlib.contextmanager
    def open(self, name: str) -> Iterator[IO[bytes]]:
        """Open the staged file ``name`` for binary writing (e.g. ``result.save(fh)``).

        Raises:
            OutputError: the file cannot be written (full disk, file too large), naming it.
        """
        tmp = self.path(name)
        fix = "free disk space or choose another location; the earlier files are unchanged"
        with output_errors(self.directory / name, fix=fix), open(tmp, "wb") as fh:  # atomic: staged, renamed at the end
            yield fh

    def write(self, name: str, data: bytes | str) -> Path:
        """Stage ``data`` as the file ``name``."""
        with self.open(name) as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        return self.directory / name

    def write_json(self, name: str, obj: Any, *, indent: int | None = 2, **kwargs: Any) -> Path:
        """Stage ``obj`` as JSON in the file ``name``."""
        kwargs.setdefault("allow_nan", False)
        return self.write(name, json.dumps(obj, indent=indent, **kwargs) + "\n")


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends (main thread, POSIX); elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    mask = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, mask)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def atomic_group(directory: str | os.PathLike[str]) -> Iterator[_Group]:
    """Stage several files in ``directory`` and rename them into place together.

    ``with atomic_group(out) as g: result.save(g.path("run.npz")); g.write_json("metrics.json", m)``.
    Nothing replaces an existing file until every file of the group is written; on any exception
    every temporary is removed and the directory keeps its earlier files.
    """
    d = check_writable(directory)
    group = _Group(d)
    try:
        yield group
        for _, tmp in group.staged:
            if not tmp.exists():
                raise OutputError(tmp, "was staged but never written", "write every path the group hands out")
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        with _signals_deferred():
            for target, tmp in group.staged:
                os.replace(tmp, target)
    except BaseException:
        for _, tmp in group.staged:
            _unlink_quietly(tmp)
        raise
    _fsync_dir(d)


def append_line(path: str | os.PathLike[str], line: str) -> Path:
    """Append one line of text to ``path`` (created if missing) with a single ``write``, then fsync.

    For append-only journals: a reader sees whole lines, except that a kill during the write can cut
    the last one (readers drop a last line without its newline). The line must not contain a newline.

    Raises:
        OutputError: the file cannot be written (full disk, no permission).
    """
    if "\n" in line:
        raise ParameterError("append_line writes one line: the text must not contain a newline")
    target = Path(path)
    data = (line + "\n").encode("utf-8")
    with output_errors(target, "could not be appended to"):
        target.parent.mkdir(parents=True, exist_ok=True)
        with _signals_deferred():  # a line is appended whole or not at all, whatever signal comes
            fd = os.open(target, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            try:
                size = os.fstat(fd).st_size
                written = 0
                try:
                    written = os.write(fd, data)
                    if written != len(data):
                        raise OSError(28, "short write (disk full?)")
                except OSError:
                    with contextlib.suppress(OSError):
                        os.ftruncate(fd, size)  # no partial line stays in front of the next append
                    raise
                os.fsync(fd)
            finally:
                os.close(fd)
    return target

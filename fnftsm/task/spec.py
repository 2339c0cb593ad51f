"""Tool paths from text: ``kind:key=value,...`` specifications and CSV/JSON files.

Used by ``--path`` on the command line, by scenario files and by :class:`~fnftsm.studies.Case`:

- ``circle:radius=0.1,period=4,plane=xy`` (also ``center=x/y/z``, ``start_angle``, ``sweep`` [rad]);
- ``lissajous:amplitude=0.1/0.05,frequency=0.25/0.5,plane=xy`` (also ``phase``, ``center``);
- ``line:offset=0.1/0/0,duration=2`` (a relative line from the tool's home position and back; ``stay=1``
  ends at the offset instead);
- a file name: ``*.csv`` (columns ``t,x,y,z`` or ``t,x,y,z,qx,qy,qz,qw``, a header line allowed) or
  ``*.json`` (``{"t": [...], "position": [[x, y, z], ...], "quaternion": [[qx, qy, qz, qw], ...]}``, the
  quaternions optional, or a path description ``{"type": "circle", ...}``).

Vectors inside a specification are separated by ``/`` (a comma separates the keys). Files are read through
:func:`fnftsm._io.read_input` (regular files only, at most :data:`MAX_PATH_FILE_BYTES`), with at most
:data:`MAX_PATH_ROWS` rows.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from fnftsm._io import read_input
from fnftsm.errors import InputFileError, ParameterError
from fnftsm.task.paths import PATH_KINDS, CirclePath, LinePath, LissajousPath, Path, SampledPath, path_from_dict

__all__ = ["MAX_PATH_FILE_BYTES", "MAX_PATH_ROWS", "SPEC_KINDS", "parse_path", "path_description", "read_path_file"]

#: Largest path file read [bytes].
MAX_PATH_FILE_BYTES = 16 * 2**20
#: Most samples a path file may hold.
MAX_PATH_ROWS = 100_000

#: Specification kinds -> their keys (for messages).
SPEC_KINDS: dict[str, tuple[str, ...]] = {
    "circle": ("radius", "period", "plane", "center", "start_angle", "sweep"),
    "lissajous": ("amplitude", "frequency", "phase", "plane", "center"),
    "line": ("offset", "duration", "stay"),
}

_VECTOR_KEYS = {"center", "amplitude", "frequency", "phase", "offset"}


def _number(kind: str, key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"--path {kind}: {key} = {text!r} must be a number") from None
    if not math.isfinite(value):
        raise ParameterError(f"--path {kind}: {key} = {text!r} must be finite")
    return value


def _value(kind: str, key: str, text: str) -> Any:
    if key == "plane":
        if "/" in text:
            return [_number(kind, "plane normal", t) for t in text.split("/")]
        return text
    if key in _VECTOR_KEYS:
        return [_number(kind, key, t) for t in text.split("/")]
    return _number(kind, key, text)


def _spec(text: str) -> Path:
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    args: dict[str, Any] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not value.strip():
            raise ParameterError(
                f"--path {text!r}: {item!r} is not key=value; write e.g. circle:radius=0.1,period=4,plane=xy"
            )
        if key not in SPEC_KINDS[kind]:
            raise ParameterError(f"--path {kind}: unknown key {key!r}; valid keys: {', '.join(SPEC_KINDS[kind])}")
        if key in args:
            raise ParameterError(f"--path {kind}: key {key!r} is given twice")
        args[key] = _value(kind, key, value.strip())
    if kind == "circle":
        missing = [k for k in ("radius", "period") if k not in args]
        if missing:
            raise ParameterError(f"--path circle needs {' and '.join(missing)}, e.g. circle:radius=0.1,period=4")
        return CirclePath(**args)
    if kind == "lissajous":
        return LissajousPath(**args)
    if "offset" not in args or "duration" not in args:
        raise ParameterError("--path line needs offset and duration, e.g. line:offset=0.1/0/0,duration=2")
    offset = np.asarray(args["offset"], dtype=float)
    if offset.shape != (3,):
        raise ParameterError(f"--path line: offset = {args['offset']} must be x/y/z [m]")
    d = float(args["duration"])
    if d <= 0:
        raise ParameterError(f"--path line: duration = {d!r} s must be > 0")
    if args.get("stay"):
        return LinePath([np.zeros(3), offset], [0.0, d], relative=True)
    return LinePath([np.zeros(3), offset, np.zeros(3)], [0.0, d / 2, d], relative=True)


def _rows_checked(p: FilePath, n: int) -> None:
    if n > MAX_PATH_ROWS:
        raise ParameterError(
            f"--path {os.fspath(p)!r} has {n} samples, over the {MAX_PATH_ROWS} a path may have; resample it"
        )


def _from_csv(p: FilePath, text: str) -> Path:
    rows = [r for r in csv.reader(io.StringIO(text)) if r and not r[0].lstrip().startswith("#")]
    if rows and not _is_number(rows[0][0]):
        rows = rows[1:]  # a header
    _rows_checked(p, len(rows))
    widths = {len(r) for r in rows}
    if not rows or not widths <= {4, 8} or len(widths) != 1:
        raise ParameterError(
            f"--path {os.fspath(p)!r}: every row must have 4 columns t,x,y,z or 8 columns t,x,y,z,qx,qy,qz,qw "
            f"(found {sorted(widths) or 'no rows'})"
        )
    try:
        data = np.array([[float(x) for x in r] for r in rows])
    except ValueError as exc:
        raise ParameterError(f"--path {os.fspath(p)!r}: {exc}; every cell must be a number") from None
    quat = data[:, 4:8] if data.shape[1] == 8 else None
    return SampledPath(data[:, 0], data[:, 1:4], quat, source=p.name)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _from_json(p: FilePath, text: str) -> Path:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError(f"--path {os.fspath(p)!r} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if isinstance(data, dict) and "type" in data:
        return path_from_dict(data)
    if not isinstance(data, dict) or "t" not in data or "position" not in data:
        raise ParameterError(
            f"--path {os.fspath(p)!r}: a JSON path is {{'t': [...], 'position': [[x, y, z], ...], "
            "'quaternion': [[qx, qy, qz, qw], ...] (optional)}, or a description {'type': 'circle', ...}"
        )
    unknown = sorted(set(data) - {"t", "position", "quaternion"})
    if unknown:
        raise ParameterError(
            f"--path {os.fspath(p)!r}: unknown key(s) {', '.join(unknown)}; valid: t, position, quaternion"
        )
    if isinstance(data["t"], list):
        _rows_checked(p, len(data["t"]))
    try:
        t = np.asarray(data["t"], dtype=float)
        pos = np.asarray(data["position"], dtype=float)
        quat = None if data.get("quaternion") is None else np.asarray(data["quaternion"], dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"--path {os.fspath(p)!r}: t, position and quaternion must hold numbers") from None
    return SampledPath(t, pos, quat, source=p.name)


def read_path_file(path: str | os.PathLike[str]) -> Path:
    """Read a path from a CSV or JSON file (see the module docstring); bounded, regular files only.

    Raises:
        ParameterError: a missing or malformed file (the message names the rule).
        InputFileError: a FIFO, a device or a directory, or a file over :data:`MAX_PATH_FILE_BYTES`.
    """
    p = FilePath(path)
    if p.suffix.lower() not in {".csv", ".json"}:
        raise ParameterError(
            f"--path {os.fspath(p)!r} is not a specification (kinds: {', '.join(SPEC_KINDS)}, e.g. "
            "circle:radius=0.1,period=4,plane=xy) nor a .csv/.json file"
        )
    try:
        raw = read_input(p, "path file", limit=MAX_PATH_FILE_BYTES, too_large="resample it (a few samples per cm)")
    except FileNotFoundError:
        raise ParameterError(f"--path {os.fspath(p)!r}: no such file") from None
    except InputFileError:
        raise
    except OSError as exc:
        raise ParameterError(f"--path {os.fspath(p)!r}: cannot read it ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"--path {os.fspath(p)!r} is not UTF-8 text; pass a .csv or .json file") from None
    if p.suffix.lower() == ".json":
        return _from_json(p, text)
    return _from_csv(p, text)


def parse_path(value: str | os.PathLike[str] | dict[str, Any] | Path) -> Path:
    """A path from a specification string, a file name, a description dict or a Path (returned as is).

    Raises:
        ParameterError: an unknown kind or key, a bad value, or a bad file.
    """
    if isinstance(value, Path):
        return value
    if isinstance(value, dict):
        return path_from_dict(value)
    text = os.fspath(value)
    kind = text.partition(":")[0].strip().lower()
    if kind in SPEC_KINDS and (":" in text or text.strip().lower() == kind):
        return _spec(text)
    if kind in PATH_KINDS and ":" in text:
        raise ParameterError(
            f"--path {kind}: from text, the kinds are {', '.join(SPEC_KINDS)}; read samples from a file"
        )
    return read_path_file(text)


def path_description(value: str | os.PathLike[str] | dict[str, Any] | Path) -> dict[str, Any]:
    """The JSON description of a path given as for :func:`parse_path` (what a Case stores)."""
    return parse_path(value).to_dict()

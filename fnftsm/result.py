"""The simulation result: time-major arrays plus JSON metadata, saved to one ``.npz`` file.

All time series are time-major: row ``k`` is sample ``k`` at time ``t[k]``, shape (N, nq)
for configurations and (N, nv) for everything in the tangent space. The tracking error follows
the paper's sign, ``e = q_ref ⊖ q`` (eq. 9), computed by the simulator in the tangent space.

A :class:`Result` never plots; metrics (:mod:`fnftsm.metrics`), plots and replays read it, so a
saved run can be re-analysed without re-simulating.
"""

from __future__ import annotations

import copy
import importlib.metadata
import json
import math
import os
import platform
import re
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._io import atomic_open, jsonable, open_input, output_errors
from fnftsm._limits import memory_limit
from fnftsm.errors import InputFileError, ParameterError, ResultFileError, ShapeError

__all__ = ["ARRAY_NAMES", "Result", "package_versions"]

FloatArray = NDArray[np.float64]

#: Names of the arrays of a :class:`Result`, in order; each is saved under this name.
ARRAY_NAMES: tuple[str, ...] = (
    "t",
    "q",
    "v",
    "tau",
    "tau_cmd",
    "q_ref",
    "v_ref",
    "a_ref",
    "e",
    "tau_dist",
    "tau_hat",
    "s",
)
_NQ_ARRAYS = ("q", "q_ref")
_SIGNAL_PREFIX = "signal:"
_METADATA_KEY = "metadata"
_FORMAT_KEY = "fnftsm_result_format"
_FORMAT_VERSION = 1

_R = TypeVar("_R", bound="Result")


def package_versions() -> dict[str, str | None]:
    """Return the versions of fnftsm, numpy, scipy and pin (Pinocchio), and Python's.

    Versions come from installed distribution metadata, so nothing is imported; a package that
    is not installed maps to None.

    Returns:
        ``{"fnftsm": ..., "numpy": ..., "scipy": ..., "pin": ..., "python": ...}``.
    """
    versions: dict[str, str | None] = {}
    for dist in ("fnftsm", "numpy", "scipy", "pin"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = None
    versions["python"] = platform.python_version()
    return versions


def _normalize_metadata(metadata: Any) -> dict[str, Any]:
    """Return ``metadata`` as plain JSON types (what a save/load round trip gives)."""
    if not isinstance(metadata, dict):
        raise ParameterError(f"metadata must be a dict, got {type(metadata).__name__}; pass a JSON-serializable dict")
    try:
        text = json.dumps(jsonable(metadata))
    except (TypeError, ValueError) as exc:
        raise ParameterError(
            f"metadata must be JSON-serializable ({exc}); store numbers, strings, lists and dicts "
            "(numpy scalars and arrays are converted)"
        ) from exc
    normalized: dict[str, Any] = json.loads(text)
    return normalized


@dataclass(eq=False)
class Result:
    """Arrays and metadata of one simulation run.

    Arrays are float64 and time-major; N is the number of samples (N >= 1), nq the
    configuration size and nv the velocity size (nq > nv with continuous joints).
    Units are for revolute joints; prismatic joints use [m], [m/s], [N].

    Attributes:
        t: sample times [s], shape (N,), strictly increasing.
        q: configuration [rad], shape (N, nq).
        v: velocity [rad/s], shape (N, nv).
        tau: applied joint torque after saturation [N·m], shape (N, nv).
        tau_cmd: torque requested by the controller before saturation [N·m], shape (N, nv).
        q_ref: reference configuration [rad], shape (N, nq).
        v_ref: reference velocity [rad/s], shape (N, nv).
        a_ref: reference acceleration [rad/s²], shape (N, nv).
        e: tracking error ``q_ref ⊖ q`` in the tangent space [rad], shape (N, nv) (paper eq. 9).
        tau_dist: true external disturbance torque [N·m], shape (N, nv).
        tau_hat: observer estimate of the disturbance [N·m], shape (N, nv); zeros if none.
        s: sliding variable, shape (N, nv); zeros if the controller has none.
        signals: extra logged controller signals by name; each array has N rows (first axis is
            time) and any trailing shape and numeric or boolean dtype.
        metadata: JSON-serializable run description (robot spec, nq, nv, joint names,
            controller name and parameters, mode, dt, seed, package versions, status
            "complete" or "diverged", divergence info...). It is normalized to plain JSON types
            at construction (tuples become lists, numpy scalars Python numbers), so it compares
            equal after a save/load round trip.

    Raises:
        ShapeError: an array has the wrong shape; the message names it.
        ParameterError: ``t`` is not strictly increasing, a signal has an unsupported dtype,
            or the metadata is not JSON-serializable.
    """

    t: FloatArray
    q: FloatArray
    v: FloatArray
    tau: FloatArray
    tau_cmd: FloatArray
    q_ref: FloatArray
    v_ref: FloatArray
    a_ref: FloatArray
    e: FloatArray
    tau_dist: FloatArray
    tau_hat: FloatArray
    s: FloatArray
    signals: dict[str, NDArray[Any]] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ARRAY_NAMES:
            if np.iscomplexobj(getattr(self, name)):
                raise ParameterError(f"{name} is complex; a Result holds real arrays (pass .real if that is meant)")
        t = np.asarray(self.t, dtype=np.float64)
        if t.ndim != 1 or t.size < 1:
            raise ShapeError("t", (-1,), t.shape, "pass the sample times as a non-empty 1-D array [s]")
        n = t.size
        if n > 1 and not np.all(np.diff(t) > 0):
            k = int(np.flatnonzero(~(np.diff(t) > 0))[0])
            raise ParameterError(
                f"t must be strictly increasing, but t[{k}] = {t[k]!r} s and t[{k + 1}] = {t[k + 1]!r} s; "
                "log each sample once, in time order"
            )
        self.t = t
        q = np.asarray(self.q, dtype=np.float64)
        v = np.asarray(self.v, dtype=np.float64)
        if q.ndim != 2 or q.shape[0] != n:
            raise ShapeError("q", (n, -1), q.shape, "q must be time-major (N, nq) with N = len(t)")
        if v.ndim != 2 or v.shape[0] != n:
            raise ShapeError("v", (n, -1), v.shape, "v must be time-major (N, nv) with N = len(t)")
        nq, nv = q.shape[1], v.shape[1]
        if nq < nv:
            raise ShapeError("q", (n, nv), q.shape, f"nq = {nq} must be >= nv = {nv}")
        for name in ARRAY_NAMES[1:]:
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            width = nq if name in _NQ_ARRAYS else nv
            if arr.shape != (n, width):
                raise ShapeError(
                    name,
                    (n, width),
                    arr.shape,
                    f"{name} must be time-major (N, {'nq' if name in _NQ_ARRAYS else 'nv'})"
                    f" with N = len(t) = {n}, nq = {nq}, nv = {nv}",
                )
            setattr(self, name, arr)
        if not isinstance(self.signals, dict):
            raise ParameterError(f"signals must be a dict of arrays, got {type(self.signals).__name__}")
        signals: dict[str, NDArray[Any]] = {}
        for key, value in self.signals.items():
            if not isinstance(key, str) or not key:
                raise ParameterError(f"signal names must be non-empty strings, got {key!r}")
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise ParameterError(f"signal {key!r} has dtype {arr.dtype}; signals must be numeric or boolean arrays")
            if arr.ndim < 1 or arr.shape[0] != n:
                raise ShapeError(
                    f"signals[{key!r}]", (n,), arr.shape, f"a signal must have one row per sample, N = {n}"
                )
            signals[key] = arr
        self.signals = signals
        self.metadata = _normalize_metadata(self.metadata)

    # ----------------------------------------------------------------- construction helpers

    @classmethod
    def from_arrays(
        cls: type[_R],
        t: ArrayLike,
        q: ArrayLike,
        v: ArrayLike,
        *,
        tau: ArrayLike | None = None,
        tau_cmd: ArrayLike | None = None,
        q_ref: ArrayLike | None = None,
        v_ref: ArrayLike | None = None,
        a_ref: ArrayLike | None = None,
        e: ArrayLike | None = None,
        tau_dist: ArrayLike | None = None,
        tau_hat: ArrayLike | None = None,
        s: ArrayLike | None = None,
        signals: dict[str, ArrayLike] | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> _R:
        """Build a result, filling omitted arrays with defaults (handy for tests and imports).

        Defaults: ``tau``, ``v_ref``, ``a_ref``, ``tau_dist``, ``tau_hat``, ``s`` are zeros;
        ``tau_cmd`` equals ``tau`` (no saturation); ``q_ref`` equals ``q``; ``e`` is
        ``q_ref - q``, which is right only when nq == nv (otherwise pass ``e``).

        Args:
            t: sample times [s], shape (N,).
            q: configurations, shape (N, nq).
            v: velocities, shape (N, nv).
            tau: applied torque [N·m], shape (N, nv).
            tau_cmd: requested torque [N·m], shape (N, nv).
            q_ref: reference configuration, shape (N, nq).
            v_ref: reference velocity, shape (N, nv).
            a_ref: reference acceleration, shape (N, nv).
            e: tracking error, shape (N, nv).
            tau_dist: disturbance torque [N·m], shape (N, nv).
            tau_hat: disturbance estimate [N·m], shape (N, nv).
            s: sliding variable, shape (N, nv).
            signals: extra signals, each with N rows.
            metadata: JSON-serializable metadata.

        Returns:
            The validated result.

        Raises:
            ParameterError: ``e`` is omitted while nq != nv.
            ShapeError: an array has a wrong shape.
        """
        q_arr = np.asarray(q, dtype=np.float64)
        v_arr = np.asarray(v, dtype=np.float64)
        if v_arr.ndim != 2:
            raise ShapeError("v", (-1, -1), v_arr.shape, "v must be time-major (N, nv)")

        def _or_zeros(x: ArrayLike | None) -> FloatArray:
            return np.zeros(v_arr.shape) if x is None else np.asarray(x, dtype=np.float64)

        tau_arr = _or_zeros(tau)
        q_ref_arr = q_arr.copy() if q_ref is None else np.asarray(q_ref, dtype=np.float64)
        if e is None:
            if q_arr.shape != v_arr.shape or q_ref_arr.shape != q_arr.shape:
                raise ParameterError(
                    f"e cannot default to q_ref - q: q has shape {q_arr.shape}, q_ref {q_ref_arr.shape} "
                    f"and v {v_arr.shape} (nq != nv); pass e (tangent-space error, shape (N, nv))"
                )
            e_arr = q_ref_arr - q_arr
        else:
            e_arr = np.asarray(e, dtype=np.float64)
        return cls(
            t=np.asarray(t, dtype=np.float64),
            q=q_arr,
            v=v_arr,
            tau=tau_arr,
            tau_cmd=tau_arr.copy() if tau_cmd is None else np.asarray(tau_cmd, dtype=np.float64),
            q_ref=q_ref_arr,
            v_ref=_or_zeros(v_ref),
            a_ref=_or_zeros(a_ref),
            e=e_arr,
            tau_dist=_or_zeros(tau_dist),
            tau_hat=_or_zeros(tau_hat),
            s=_or_zeros(s),
            signals={k: np.asarray(x) for k, x in (signals or {}).items()},
            metadata=dict(metadata or {}),
        )

    # ----------------------------------------------------------------------------- sizes

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.size)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def nq(self) -> int:
        """Configuration size."""
        return int(self.q.shape[1])

    @property
    def nv(self) -> int:
        """Velocity (tangent-space) size."""
        return int(self.v.shape[1])

    @property
    def duration(self) -> float:
        """Time span ``t[-1] - t[0]`` [s] (0 for a single sample)."""
        return float(self.t[-1] - self.t[0])

    @property
    def follows_tool_path(self) -> bool:
        """Whether the run tracked a task-space tool path (its reference was a ``TaskReference``)."""
        return bool((self.metadata.get("reference") or {}).get("type") == "TaskReference")

    # --------------------------------------------------------------------------- slicing

    def _take(self: _R, index: slice | NDArray[np.intp]) -> _R:
        arrays = {name: np.array(getattr(self, name)[index]) for name in ARRAY_NAMES}
        signals = {k: np.array(x[index]) for k, x in self.signals.items()}
        return type(self)(**arrays, signals=signals, metadata=copy.deepcopy(self.metadata))

    def truncated(self: _R, n: int) -> _R:
        """Return a copy holding the first ``n`` samples (metadata copied unchanged).

        Args:
            n: number of samples to keep, 1 <= n <= N.

        Raises:
            ParameterError: ``n`` is out of range.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= self.n_samples:
            raise ParameterError(
                f"n = {n!r} must be an integer with 1 <= n <= N = {self.n_samples}; pass the number of samples to keep"
            )
        return self._take(slice(0, int(n)))

    def slice_time(self: _R, t0: float, t1: float) -> _R:
        """Return a copy holding the samples with ``t0 <= t <= t1`` (metadata copied unchanged).

        Args:
            t0: start time [s], inclusive.
            t1: end time [s], inclusive, >= t0.

        Raises:
            ParameterError: ``t1 < t0``, a bound is not finite, or no sample lies in the window.
        """
        t0f, t1f = float(t0), float(t1)
        if np.isnan(t0f) or np.isnan(t1f) or t1f < t0f:
            raise ParameterError(f"time window [{t0!r}, {t1!r}] s must satisfy t0 <= t1; swap or fix the bounds")
        index = np.flatnonzero((self.t >= t0f) & (self.t <= t1f))
        if index.size == 0:
            raise ParameterError(
                f"no sample in [{t0f:g}, {t1f:g}] s; the run covers [{float(self.t[0]):g}, {float(self.t[-1]):g}] s"
            )
        return self._take(slice(int(index[0]), int(index[-1]) + 1))

    # ------------------------------------------------------------------------------ I/O

    def save(self, path: str | os.PathLike[str] | IO[bytes], *, compress: bool = False) -> Path:
        """Save to one ``.npz`` file, atomically.

        Arrays are stored under their attribute names (``t``, ``q``, ..., ``s``), each signal
        under ``"signal:NAME"``, the metadata as a 0-d string array holding JSON under
        ``"metadata"``, plus a format marker ``"fnftsm_result_format"``. No pickling.

        The file is written to a temporary file in the target directory, fsynced and renamed
        over the target, so an interrupt, a full disk or a crash leaves either the earlier file or
        the new one, never a partial file (see :mod:`fnftsm._io`).

        Args:
            path: file path (``.npz`` is appended unless the name ends with ``.npz`` in any case),
                or an open binary file to write into (e.g. from ``fnftsm._io.atomic_group``).
            compress: use zip deflate compression (lossless; smaller files, much slower to write).

        Returns:
            The path written (for a file object: its ``name``).

        Raises:
            OutputError: the file cannot be written (the message names it and the reason).
        """
        payload: dict[str, Any] = {name: getattr(self, name) for name in ARRAY_NAMES}
        for key, value in self.signals.items():
            payload[_SIGNAL_PREFIX + key] = value
        payload[_METADATA_KEY] = np.array(json.dumps(_normalize_metadata(self.metadata)))
        payload[_FORMAT_KEY] = np.array(_FORMAT_VERSION)
        saver = np.savez_compressed if compress else np.savez
        if hasattr(path, "write"):
            saver(path, **payload)
            return Path(getattr(path, "name", ""))
        p = Path(os.fspath(path))
        if p.suffix.lower() != ".npz":
            p = p.with_name(p.name + ".npz")
        with output_errors(p), atomic_open(p, "wb") as fh:
            saver(fh, **payload)
        return p

    @classmethod
    def load(cls: type[_R], path: str | os.PathLike[str], *, max_bytes: float | None = None) -> _R:
        """Load a result saved by :meth:`save`; the round trip is exact.

        The file is checked before anything large is allocated: its format marker, every entry's
        npy header (numeric or boolean dtypes only, no objects or strings but the metadata text,
        a data size that matches the header), the total decompressed size against ``max_bytes``,
        and the nesting depth of the metadata. Nothing is unpickled.

        Args:
            path: path of the ``.npz`` file.
            max_bytes: largest total decompressed size to accept [bytes] (default: the memory
                limit of :func:`fnftsm._limits.memory_limit`, half the available memory unless
                ``FNFTSM_MEMORY_LIMIT`` says otherwise).

        Returns:
            The result.

        Raises:
            FileNotFoundError: ``path`` does not exist.
            InputFileError: ``path`` is not a regular file (a FIFO, a device, or a symlink to one), or is
                larger than ``max_bytes``.
            ResultFileError: the file is not a readable saved Result (not an archive, truncated,
                corrupt, a foreign or newer format, oversized, or invalid content); the message
                names the file and what is wrong.
        """
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"no result file at {os.fspath(p)!r}; pass the run.npz that simulate wrote")
        if p.is_dir():
            raise ResultFileError(p, "it is a directory (pass the run.npz file inside it)")
        limit = memory_limit() if max_bytes is None else float(max_bytes)
        try:
            contents = _read_npz(p, limit)
            return _from_contents(cls, p, contents)
        except (ResultFileError, InputFileError):
            raise
        except (ParameterError, ShapeError) as exc:
            raise ResultFileError(p, f"its content is invalid ({exc})") from exc
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, KeyError, TypeError) as exc:
            raise ResultFileError(p, f"it cannot be read ({type(exc).__name__}: {exc})") from exc
        except (MemoryError, RecursionError) as exc:
            raise ResultFileError(p, f"it is too large or too deeply nested to load ({type(exc).__name__})") from exc

    def __repr__(self) -> str:
        status = self.metadata.get("status", "?")
        return (
            f"Result(N={self.n_samples}, t=[{self.t[0]:.6g}, {self.t[-1]:.6g}] s, nq={self.nq}, "
            f"nv={self.nv}, signals={sorted(self.signals)}, status={status!r})"
        )


#: Largest nesting depth accepted in a saved result's metadata (runs write about 6).
MAX_METADATA_DEPTH = 64
#: Largest npy header accepted [bytes] (numpy writes 128 for these arrays).
_MAX_HEADER = 10_000


def _json_depth(text: str) -> int:
    """Deepest nesting of ``[`` and ``{`` in JSON text, strings skipped (linear, no recursion)."""
    stripped = re.sub(r'"(?:[^"\\]|\\.)*"', '""', text)
    codes = np.frombuffer(stripped.encode("utf-8", "replace"), dtype=np.uint8)
    step = (codes == ord("[")).astype(np.int64) + (codes == ord("{")) - (codes == ord("]")) - (codes == ord("}"))
    return int(np.cumsum(step).max()) if step.size else 0


def _read_npz(p: Path, limit: float) -> dict[str, NDArray[Any]]:
    """Read every entry of a Result archive with its header and size checked first.

    Only a regular file is opened (a FIFO or ``/dev/zero`` is refused before a byte is read), its
    size is bounded by ``limit`` too, and the archive is read from that one open descriptor.
    """
    fix = "raise max_bytes (CLI: FNFTSM_MEMORY_LIMIT=BYTES) if the run is genuine"
    with open_input(p, "saved run", limit=limit, too_large=fix) as raw:
        return _read_archive(p, raw, limit)


def _read_archive(p: Path, raw: IO[bytes], limit: float) -> dict[str, NDArray[Any]]:
    if not zipfile.is_zipfile(raw):
        raw.seek(0)
        if raw.read(6) == b"\x93NUMPY":
            raise ResultFileError(p, "it holds a single array (.npy), not a saved Result (.npz archive)")
        raise ResultFileError(p, "it is not an .npz (zip) archive (truncated, or another kind of file)")
    raw.seek(0)
    contents: dict[str, NDArray[Any]] = {}
    with zipfile.ZipFile(raw) as zf:
        infos = zf.infolist()
        names = [i.filename for i in infos]
        if len(names) != len(set(names)):
            raise ResultFileError(p, "it has duplicate entries")
        total = sum(i.file_size for i in infos)
        if total > limit:
            raise ResultFileError(
                p,
                f"it decompresses to {total / 1e6:.4g} MB, over the limit of {limit / 1e6:.4g} MB "
                "(max_bytes, or FNFTSM_MEMORY_LIMIT)",
            )
        if _FORMAT_KEY + ".npy" not in names:
            raise ResultFileError(p, f"its format marker {_FORMAT_KEY!r} is missing (not written by Result.save)")
        for info in infos:
            if not info.filename.endswith(".npy"):
                raise ResultFileError(p, f"entry {info.filename!r} is not an npy array")
            key = info.filename[: -len(".npy")]
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh, max_header_size=_MAX_HEADER)
                elif version in ((2, 0), (3, 0)):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh, max_header_size=_MAX_HEADER)
                else:  # pragma: no cover - read_magic refuses others
                    raise ResultFileError(p, f"entry {key!r} has npy version {version}")
                header_len = fh.tell()
                text_entry = key == _METADATA_KEY
                if dtype.hasobject or (dtype.kind not in "biuf" and not (text_entry and dtype.kind == "U")):
                    raise ResultFileError(
                        p, f"entry {key!r} has dtype {dtype} (only numeric and boolean arrays are read)"
                    )
                if text_entry and shape != ():
                    raise ResultFileError(p, f"entry {key!r} must be a 0-d text array, has shape {shape}")
                count = math.prod(shape)
                if count * dtype.itemsize != info.file_size - header_len:
                    raise ResultFileError(
                        p,
                        f"entry {key!r}: its header says shape {shape} of {dtype} ({count * dtype.itemsize} bytes) "
                        f"but it holds {info.file_size - header_len} bytes",
                    )
                data = fh.read(count * dtype.itemsize)
                if len(data) != count * dtype.itemsize:
                    raise ResultFileError(p, f"entry {key!r} is truncated")
            arr = np.frombuffer(data, dtype=dtype, count=count)
            arr = arr.reshape(shape, order="F" if fortran else "C").copy()
            contents[key] = arr
    return contents


def _from_contents(cls: type[_R], p: Path, contents: dict[str, NDArray[Any]]) -> _R:
    marker = contents[_FORMAT_KEY]
    if marker.shape != () or marker.dtype.kind not in "iu":
        raise ResultFileError(p, f"its format marker {_FORMAT_KEY!r} is not an integer")
    version = int(marker[()])
    if version != _FORMAT_VERSION:
        newer = " (newer than this fnftsm reads: upgrade fnftsm)" if version > _FORMAT_VERSION else ""
        raise ResultFileError(p, f"it has format version {version}, this fnftsm reads {_FORMAT_VERSION}{newer}")
    missing = [name for name in (*ARRAY_NAMES, _METADATA_KEY) if name not in contents]
    if missing:
        raise ResultFileError(p, f"missing {', '.join(missing)}")
    known = {*ARRAY_NAMES, _METADATA_KEY, _FORMAT_KEY}
    unknown = [k for k in contents if k not in known and not k.startswith(_SIGNAL_PREFIX)]
    if unknown:
        raise ResultFileError(p, f"unknown entries {', '.join(map(repr, unknown))}")
    text = str(contents[_METADATA_KEY][()])
    depth = _json_depth(text)
    if depth > MAX_METADATA_DEPTH:
        raise ResultFileError(p, f"its metadata is nested {depth} levels deep (at most {MAX_METADATA_DEPTH})")
    try:
        metadata = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ResultFileError(p, f"the 'metadata' entry is not valid JSON ({exc})") from exc
    if not isinstance(metadata, dict):
        raise ResultFileError(p, "the 'metadata' entry must hold a JSON object")
    signals = {key[len(_SIGNAL_PREFIX) :]: value for key, value in contents.items() if key.startswith(_SIGNAL_PREFIX)}
    return cls(**{name: contents[name] for name in ARRAY_NAMES}, signals=signals, metadata=metadata)

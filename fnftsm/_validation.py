"""Small input-checking helpers shared by the package (not public API)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm.errors import NonFiniteError, ParameterError, ShapeError


def _real(name: str, value: Any) -> None:
    """Refuse complex input, which numpy would cast to its real part with only a warning."""
    if np.iscomplexobj(value):
        raise ParameterError(f"{name} = {value!r} is complex; pass real numbers (e.g. its .real part if meant)")


def _floats(name: str, value: Any) -> NDArray[np.float64]:
    """``value`` as a float64 array; a string or a non-number is a ParameterError naming it."""
    _real(name, value)
    if isinstance(value, bool | np.bool_):
        raise ParameterError(f"{name} = {value!r} is a bool; pass a number")
    if isinstance(value, str | bytes):
        raise ParameterError(
            f"{name} = {value!r} is a string; pass numbers, e.g. {name}=[0.0, 1.0] (or np.array([...]))"
        )
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} = {value!r} must be a number or a sequence of numbers ({exc})") from exc


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real number: a Python or numpy int or float, not a bool."""
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


def flag(name: str, value: Any) -> bool:
    """Return ``value`` as a bool when it is one (Python or numpy), or raise a named error.

    ``bool("no")`` is True: a switch read from a JSON parameter file or a scenario must be a real
    true/false, never a string or a number that happens to be truthy.
    """
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ParameterError(f"{name} = {value!r} must be True or False (true/false in a JSON or TOML file)")


def positive_int(name: str, value: Any, rule: str = "") -> int:
    """Return ``value`` as an int >= 1, or raise a named error (bools and fractional numbers refused)."""
    if not is_number(value) or not float(value).is_integer() or value < 1:
        raise ParameterError(f"{name} = {value!r} must be a whole number >= 1{' (' + rule + ')' if rule else ''}")
    return int(value)


def bounded_count(name: str, value: Any, limit: int, what: str) -> int:
    """Return ``value`` as a whole number of ``what`` in [1, ``limit``], or raise a named error.

    For counts that each cost a run and a record (held-out cases, plants, trials, samples): the bound is
    one of :mod:`fnftsm._limits`' (``MAX_CASES``, ``MAX_TRIALS``).
    """
    n = positive_int(name, value, what)
    if n > limit:
        raise ParameterError(
            f"{name} = {n:,} {what} is over the bound of {limit:,} (each one is run and kept); "
            f"give {limit:,} or fewer, or split the work into several studies"
        )
    return n


def finite_scalar(name: str, value: Any, unit: str = "") -> float:
    """Return ``value`` as a finite float, or raise a named error."""
    if not is_number(value):
        raise ParameterError(f"{name} = {value!r} must be a number{' ' + unit if unit else ''}")
    x = float(value)
    if not np.isfinite(x):
        raise ParameterError(f"{name} = {value!r}{' ' + unit if unit else ''} must be finite")
    return x


def as_vector(name: str, value: Any, size: int, *, finite: bool = True, hint: str = "") -> NDArray[np.float64]:
    """Return ``value`` as a float64 vector of shape (size,), or raise a named error (``hint``: the fix)."""
    arr = _floats(name, value)
    if arr.shape != (size,):
        raise ShapeError(name, (size,), arr.shape, hint)
    if finite and not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, arr)
    return arr


def joint_vector(name: str, value: Any) -> NDArray[np.float64]:
    """Return a copy of ``value`` as a finite float64 vector with one entry per joint (any nv >= 1), or raise."""
    arr = _floats(name, value)
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError(name, (-1,), arr.shape, "pass one coordinate per joint, shape (nv,)")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, arr)
    return arr.copy()


def per_joint(
    name: str,
    value: Any,
    size: int,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    rule: str = "",
    inf_ok: bool = False,
) -> NDArray[np.float64]:
    """Broadcast a scalar or per-joint parameter to shape (size,), checking its sign (``inf_ok``: +inf allowed)."""
    arr = _floats(name, value)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ShapeError(name, (size,), arr.shape, "pass a scalar or one value per joint")
    if inf_ok and not np.all(np.isfinite(arr) | np.isposinf(arr)):
        raise ParameterError(f"{name} = {arr.tolist()} must be > 0 or inf (no limit on that joint), not NaN or -inf")
    if not inf_ok and not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, arr)
    if positive and np.any(arr <= 0):
        raise ParameterError(
            f"{name} = {arr.tolist()} must be > 0{' (' + rule + ')' if rule else ''}; pass positive values"
        )
    if nonnegative and np.any(arr < 0):
        raise ParameterError(
            f"{name} = {arr.tolist()} must be >= 0{' (' + rule + ')' if rule else ''}; pass non-negative values"
        )
    return arr


def positive_scalar(name: str, value: Any, unit: str = "") -> float:
    """Return ``value`` as a positive finite float, or raise a named error."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} = {value!r} must be a number{' ' + unit if unit else ''}") from exc
    if not np.isfinite(x) or x <= 0:
        raise ParameterError(f"{name} = {value!r}{' ' + unit if unit else ''} must be a positive finite number")
    return x


def size_limits(max_bytes: Any, hard_max_bytes: Any) -> tuple[int, int]:
    """A soft and a hard size limit [bytes]: whole numbers >= 1, the hard one >= the soft one; else a named error."""
    soft, hard = positive_int("max_bytes", max_bytes), positive_int("hard_max_bytes", hard_max_bytes)
    if hard < soft:
        raise ParameterError(f"hard_max_bytes = {hard} must be >= max_bytes = {soft}; raise hard_max_bytes")
    return soft, hard


def html_target(path: str | os.PathLike[str]) -> Path:
    """``path`` as an HTML file name: ``.html`` appended unless the name ends with ``.html`` or ``.htm``."""
    out = Path(path)
    return out if out.suffix.lower() in {".html", ".htm"} else out.with_name(out.name + ".html")


def sample_times(t: ArrayLike) -> NDArray[np.float64]:
    """Return sample times [s] as a float64 vector (N,) (a scalar gives one sample), or raise a named error."""
    arr = np.asarray(t, dtype=np.float64)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ShapeError("t", (-1,), arr.shape, "pass a 1-D array of sample times [s]")
    return arr

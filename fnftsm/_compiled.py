"""What a part hands to the compiled control step (no numba here: parts import this module freely).

A part (surface, reaching law, observer, fractional operator) that can run compiled returns a
:class:`CompiledPart` from its ``compiled_form()``: the class whose compiled functions (defined next
to it) implement exactly its Python methods, its parameters packed as float rows, and the size of
its state. A part returns None (and the controller runs the composed
Python parts) when it has no compiled form, or when its class overrides one of the methods the
compiled function replaces (:func:`behaviour_unchanged`): a subclass can never take a path that
ignores what it changed. See ``docs/develop.md``, "Add a part and keep it fast".

The compiled functions themselves are marked :func:`kernel` next to their classes: plain Python
until :func:`compile_kernels` makes them numba functions (cached on disk), so that
``import fnftsm`` does not import numba.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CompiledPart:
    """A part's compiled form.

    Attributes:
        owner: the class whose compiled functions run the part (its kind code is derived from it).
        params: parameters, float rows of shape (rows, nv) (scalars broadcast to a row).
        state_rows: number of state rows (each of shape (nv,)) the compiled function keeps.
        arrays: further arrays the compiled function reads or updates in place (an operator's own state).
    """

    owner: type
    params: FloatArray
    state_rows: int = 0
    arrays: tuple[Any, ...] = field(default=())


def rows(nv: int, *values: Any) -> FloatArray:
    """Stack per-joint arrays and scalars (broadcast) into a float array of shape (len(values), nv)."""
    out = np.empty((len(values), nv))
    for i, v in enumerate(values):
        out[i] = np.broadcast_to(np.asarray(v, dtype=np.float64), (nv,))
    return out


def behaviour_unchanged(obj: Any, owner: type, methods: tuple[str, ...]) -> bool:
    """True when ``type(obj)`` inherits every one of ``methods`` from ``owner`` unchanged.

    The compiled function of ``owner`` reproduces exactly these methods; a subclass overriding one
    of them must run its own Python code.
    """
    cls = type(obj)
    return isinstance(obj, owner) and all(getattr(cls, m) is getattr(owner, m) for m in methods)


def compiled_part(
    obj: Any,
    owner: type,
    params: FloatArray,
    state_rows: int = 0,
    arrays: tuple[Any, ...] = (),
    extra: tuple[str, ...] = (),
) -> CompiledPart | None:
    """``CompiledPart(owner, params, state_rows, arrays)``, or None when ``type(obj)`` overrides a replaced method.

    The compiled functions of ``owner`` replace its family's ``compiled_methods`` (a class attribute of the
    family's base: e.g. ``value``, ``advance``, ``reset`` for a reaching law) and ``extra`` (its own helpers).
    """
    if not behaviour_unchanged(obj, owner, (*obj.compiled_methods, *extra)):
        return None
    return CompiledPart(owner, params, state_rows, arrays)


F = TypeVar("F", bound=Callable[..., Any])
_pending: list[Callable[..., Any]] = []
_njit: Any = None  # numba.njit(cache=True), once compile_kernels() ran


def kernel(fn: F) -> F:
    """Mark ``fn`` (module level, in numba's subset of Python) as compiled: see :func:`compile_kernels`."""
    if _njit is not None:
        return _njit(fn)
    _pending.append(fn)
    return fn


def compile_kernels() -> None:
    """Import numba and make every :func:`kernel` a numba function, in every fnftsm module that names it.

    Called when a controller is built or a plant step is set up; later kernels compile at definition.
    Each is compiled on its first call, or loaded from numba's on-disk cache (``cache=True``).
    """
    global _njit
    if _njit is not None:
        return
    import numba

    _njit = numba.njit(cache=True)
    compiled = {id(fn): (fn, _njit(fn)) for fn in _pending}
    _pending.clear()
    for name, module in list(sys.modules.items()):
        if name == "fnftsm" or name.startswith("fnftsm."):
            names = vars(module)
            for key, value in list(names.items()):
                hit = compiled.get(id(value))
                if hit is not None and hit[0] is value:
                    names[key] = hit[1]

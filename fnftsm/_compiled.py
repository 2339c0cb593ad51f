"""What a part hands to the compiled control step (no numba here: parts import this module freely).

A part (surface, reaching law, observer, fractional operator) that can run compiled returns a
:class:`CompiledPart` from its ``compiled_form()``: a kind code naming the compiled function of
:mod:`fnftsm.control._kernels` that implements exactly its Python methods, its parameters packed as
float rows, and the size of its state. A part returns None (and the controller runs the composed
Python parts) when it has no compiled form, or when its class overrides one of the methods the
compiled function replaces (:func:`behaviour_unchanged`): a subclass can never take a path that
ignores what it changed. See ``docs/develop.md``, "Add a part and keep it fast".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CompiledPart:
    """A part's compiled form.

    Attributes:
        kind: the kind code of the part's compiled function (constants in :mod:`fnftsm.control._kernels`).
        params: parameters, float rows of shape (rows, nv) (scalars broadcast to a row).
        state_rows: number of state rows (each of shape (nv,)) the compiled function keeps.
        arrays: further arrays the compiled function reads or updates in place (an operator's own state).
    """

    kind: int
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


# Kind codes of the compiled functions in fnftsm.control._kernels (0: none).
SURFACE_LINEAR = 1
SURFACE_NFTSM = 2
SURFACE_FRACTIONAL = 3
REACHING_SUPER_TWISTING = 1
REACHING_BOUNDARY_LAYER = 2
REACHING_POWER_RATE = 3
OBSERVER_NONE = 1
OBSERVER_MOMENTUM = 2
OPERATOR_OUSTALOUP = 1

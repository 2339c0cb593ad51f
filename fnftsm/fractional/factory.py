"""The factory :func:`derivative` and the batch helper :func:`apply`."""

from __future__ import annotations

from typing import Any

import numpy as np

from fnftsm.errors import NonFiniteError, ParameterError, ShapeError
from fnftsm.fractional.base import FloatArray, FractionalOperator, check_dt
from fnftsm.fractional.gl import GrunwaldLetnikov
from fnftsm.fractional.l1 import L1Caputo
from fnftsm.fractional.oustaloup import OustaloupOperator
from fnftsm.fractional.soe import SOECaputo

SCHEMES: dict[str, tuple[type[FractionalOperator], tuple[str, ...]]] = {
    "gl": (GrunwaldLetnikov, ("capacity",)),
    "l1": (L1Caputo, ("variant", "capacity")),
    "soe": (SOECaputo, ("variant", "horizon", "tol")),
    "oustaloup": (OustaloupOperator, ("band", "N", "refined", "hold")),
}
"""Scheme name -> (operator class, accepted keyword options)."""


def derivative(
    order: float,
    dt: float,
    scheme: str = "soe",
    semantics: str = "caputo",
    channels: int = 1,
    **scheme_options: Any,
) -> FractionalOperator:
    """Build an online fractional-derivative operator D^order for ``channels`` signals.

    Schemes (all support 0 < order < 1 and both semantics):

    - "gl": full-memory Grünwald–Letnikov, O(dt), O(n) cost; option ``capacity``.
    - "l1": full-memory L1 (``variant="linear"``, O(dt^(2-order))) or L1-2
      (``variant="quadratic"``, O(dt^(3-order))); options ``variant``, ``capacity``.
    - "soe": L1 / L1-2 with a sum-of-exponentials history, constant cost; options
      ``variant``, ``horizon`` [s] (default 1e6 dt), ``tol`` (default 1e-10).
    - "oustaloup": FOMCON's band-limited filter, exact ZOH; options ``band`` [rad/s]
      (default (1e-3, 1e3)), ``N`` (default 5), ``refined`` (default False), ``hold``
      ("foh" default: input linear between samples; "zoh": constant).

    Args:
        order: derivative order, 0 < order < 1 [-].
        dt: sampling period [s].
        scheme: one of "gl", "l1", "soe", "oustaloup".
        semantics: "caputo" (derivative of x - x(0)) or "rl" (Riemann–Liouville of the raw
            signal: what GL and filters started at rest compute, and what FOMCON simulations use).
        channels: number of signals fed per step.
        **scheme_options: options of the scheme (see above); unknown names are errors.

    Returns:
        The operator; call ``step(x)`` once per sample, x of shape (channels,).

    Raises:
        ParameterError: unknown scheme or option, or an invalid value.

    Example:
        >>> op = derivative(0.9, 1e-3, scheme="oustaloup", semantics="rl", channels=2, band=(1e-2, 30.0))
        >>> y = op.step(np.array([0.1, -0.2]))
    """
    if scheme not in SCHEMES:
        raise ParameterError(f"scheme = {scheme!r} is unknown; valid schemes: {', '.join(map(repr, SCHEMES))}")
    cls, allowed = SCHEMES[scheme]
    unknown = sorted(set(scheme_options) - set(allowed))
    if unknown:
        valid = ", ".join(allowed) if allowed else "none"
        raise ParameterError(f"unknown option(s) {', '.join(unknown)} for scheme {scheme!r}; valid options: {valid}")
    op: FractionalOperator = cls(order, dt, channels=channels, semantics=semantics, **scheme_options)
    return op


def apply(
    order: float,
    t_or_dt: Any,
    f_samples: Any,
    scheme: str = "soe",
    semantics: str = "caputo",
    **scheme_options: Any,
) -> FloatArray:
    """Run an operator over a whole sampled signal and return every output sample.

    Args:
        order: derivative order, 0 < order < 1 [-].
        t_or_dt: the sampling period [s], or the uniformly spaced sample times starting at 0 [s].
        f_samples: samples, shape (n,) or (n, channels) (time-major).
        scheme: see :func:`derivative`.
        semantics: see :func:`derivative`.
        **scheme_options: see :func:`derivative`.

    Returns:
        D^order f at the sample times, same shape as ``f_samples``.

    Raises:
        ParameterError: bad period or non-uniform times.
        ShapeError: samples are not 1-D or 2-D, or do not match the times.
        NonFiniteError: samples hold NaN or inf.
    """
    f = np.asarray(f_samples, dtype=np.float64)
    if f.ndim not in (1, 2) or f.shape[0] == 0:
        raise ShapeError("f_samples", (-1, -1), f.shape, "pass shape (n,) or (n, channels), time-major, n >= 1")
    if not np.all(np.isfinite(f)):
        raise NonFiniteError("f_samples", f)
    t = np.asarray(t_or_dt, dtype=np.float64)
    if t.ndim == 0:
        dt = check_dt(float(t))
    else:
        if t.shape != (f.shape[0],):
            raise ShapeError("t", (f.shape[0],), t.shape, "pass one time per sample, or the period dt")
        if f.shape[0] < 2:
            raise ParameterError("t must hold at least 2 times to define dt; pass dt instead")
        dt = check_dt(float(t[1] - t[0]))
        if abs(t[0]) > 1e-9 * dt or np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
            raise ParameterError(
                f"t must start at 0 and be uniformly spaced (t[0] = {t[0]:g}, dt from {np.diff(t).min():g} "
                f"to {np.diff(t).max():g} s); resample, or pass dt"
            )
    f2 = f.reshape(f.shape[0], -1)
    op = derivative(order, dt, scheme=scheme, semantics=semantics, channels=f2.shape[1], **scheme_options)
    out = np.empty_like(f2)
    step = op.step_unchecked
    for i in range(f2.shape[0]):
        out[i] = step(np.ascontiguousarray(f2[i]))
    return out.reshape(f.shape)

"""The paper's three methods (eqs. 31-33) as factory functions that assemble parts.

Every quantity the paper leaves open is an explicit parameter with a documented default:

- observer gain ``c = 50`` [1/s] (momentum form; the paper gives no value),
- fractional operators: ``scheme="oustaloup"`` (the paper used FOMCON), order ``N = 5``,
  Riemann–Liouville semantics (what FOMCON's filters started at rest compute; docs/theory.md,
  "Initial-value semantics"),
- band of the D^(1-alpha) operator: FOMCON's default ``(1e-3, 1e3)`` rad/s in continuous time
  (``dt=None``); in sampled data the widest band whose per-step factor ``dt a w_h^(1-alpha)`` is 1,
  i.e. ``w_h = (1 / (dt a))^(1 / (1 - alpha))`` (22.8 rad/s at 1 kHz with a = 60), shrunk until the
  built operator's per-step factor is 1 (2.0 rad/s for the refined filter, whose high-frequency gain
  is about ten times larger), because a wider
  one cannot be stable (docs/theory.md),
- band of the D^alpha operator (in s, no stability issue): ``(1e-3, 1e3)`` rad/s, limited to
  0.9 of the Nyquist frequency.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fnftsm._validation import per_joint, positive_scalar
from fnftsm.control.controller import FRICTION_FEEDBACK, SlidingModeController
from fnftsm.control.observers import DisturbanceObserver, make_observer
from fnftsm.control.reaching import SuperTwisting
from fnftsm.control.surfaces import FractionalNFTSMSurface, NFTSMSurface
from fnftsm.dynamics import RobotModel
from fnftsm.errors import ParameterError

#: FOMCON's default Oustaloup band [rad/s].
FOMCON_BAND = (1e-3, 1e3)


def method_scheme_options(scheme: str) -> list[str]:
    """The options of fractional scheme ``scheme`` that :func:`method1` takes as keywords (besides band, N, refined)."""
    from fnftsm.fractional.factory import SCHEMES

    return [o for o in SCHEMES[scheme][1] if o not in {"band", "N", "refined"}] if scheme in SCHEMES else []


def stable_upper_corner(dt: float, a: float, alpha: float, factor: float = 1.0) -> float:
    """Upper corner w_h [rad/s] at which the per-step factor ``dt a w_h^(1-alpha)`` equals ``factor``."""
    try:
        return float((factor / (dt * a)) ** (1.0 / (1.0 - alpha)))
    except OverflowError:  # alpha close to 1: no finite corner limits the factor (the Nyquist bound does)
        return math.inf


def _operators(
    nv: int,
    alpha: float,
    dt: float | None,
    a_max: float,
    scheme: str,
    semantics: str,
    band: tuple[float, float] | None,
    surface_band: tuple[float, float] | None,
    oustaloup_order: int,
    refined: bool,
    scheme_options: dict[str, Any],
) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
    from fnftsm.fractional import OustaloupFilter, derivative
    from fnftsm.fractional.factory import SCHEMES

    if semantics not in {"rl", "caputo"}:
        raise ParameterError(f"semantics = {semantics!r} must be 'rl' (Riemann–Liouville) or 'caputo'")
    if scheme not in SCHEMES:
        raise ParameterError(f"scheme = {scheme!r} is unknown; valid schemes: {', '.join(map(repr, SCHEMES))}")
    explicit = {"band": "band=", "N": "oustaloup_order=", "refined": "refined="}
    clash = sorted(set(scheme_options) & set(explicit))
    if clash:
        raise ParameterError(
            f"option(s) {', '.join(clash)} are parameters of the method: use {', '.join(explicit[k] for k in clash)}"
        )
    unknown = sorted(set(scheme_options) - set(SCHEMES[scheme][1]))
    if unknown:
        import inspect

        own = [n for n in inspect.signature(method1).parameters if n not in {"robot", "dt", "scheme_options"}]
        valid_opts = ", ".join(o for o in SCHEMES[scheme][1] if o not in explicit) or "none"
        raise ParameterError(
            f"unknown parameter(s) {', '.join(unknown)}: not a parameter of method1/method3 ({', '.join(own)}) "
            f"nor an option of scheme {scheme!r} ({valid_opts}); check the spelling"
        )
    if dt is None and scheme_options:
        raise ParameterError(
            f"option(s) {', '.join(sorted(scheme_options))} configure sampled-data operators; with dt=None the "
            "controller uses continuous-time Oustaloup filters (band=, oustaloup_order=, refined=)"
        )
    one = 1.0 - alpha
    auto_band = band is None and dt is not None and scheme == "oustaloup"
    if dt is None:
        band_1ma = FOMCON_BAND if band is None else band
        band_a = FOMCON_BAND if surface_band is None else surface_band
    else:
        nyquist = np.pi / dt
        band_1ma = band or (FOMCON_BAND[0], min(stable_upper_corner(dt, a_max, alpha), 0.9 * nyquist))
        band_a = surface_band or (FOMCON_BAND[0], min(FOMCON_BAND[1], 0.9 * nyquist))
    info: dict[str, Any] = {"fractional_scheme": scheme, "semantics": semantics}
    d_a = d_1ma = None
    if dt is not None:
        opts: dict[str, Any] = dict(scheme_options)
        opts_a: dict[str, Any] = dict(scheme_options)
        if scheme == "oustaloup":
            opts_a.update(band=band_a, N=oustaloup_order, refined=refined)
        d_a = derivative(alpha, dt, scheme=scheme, semantics=semantics, channels=nv, **opts_a)
        for _ in range(8):
            if scheme == "oustaloup":
                opts.update(band=band_1ma, N=oustaloup_order, refined=refined)
            d_1ma = derivative(one, dt, scheme=scheme, semantics=semantics, channels=nv, **opts)
            factor = dt * a_max * float(d_1ma.gain)
            if not auto_band or factor <= 1.0 + 1e-9:
                break
            # the refined filter (and the hold) change the operator's gain: shrink w_h until the factor is 1
            band_1ma = (band_1ma[0], band_1ma[1] * (1.0 / factor) ** (1.0 / one))
        info["operator_gain_1ma"] = float(d_1ma.gain)  # type: ignore[union-attr]
    cont_a = cont_1ma = None
    if scheme == "oustaloup":
        cont_a = OustaloupFilter(alpha, band=band_a, N=oustaloup_order, refined=refined)
        cont_1ma = OustaloupFilter(one, band=band_1ma, N=oustaloup_order, refined=refined)
        info.update(
            oustaloup_band_rad_s=list(band_1ma),
            surface_band_rad_s=list(band_a),
            oustaloup_order=oustaloup_order,
            refined=refined,
        )
    elif dt is None:
        raise ParameterError(
            f"scheme = {scheme!r} has no continuous-time form; continuous-time simulation needs scheme='oustaloup' "
            "(or give a control period dt for sampled-data control)"
        )
    return d_a, d_1ma, cont_a, cont_1ma, info


class _ContinuousOnly:
    """Stand-in operator for a continuous-time-only surface (dt=None): stepping it is an error."""

    def __init__(self, order: float, channels: int) -> None:
        self.order = order
        self.channels = channels
        self.gain = 0.0
        self.scheme = "continuous-only"

    def reset(self) -> None:
        """Nothing to reset."""

    def step_unchecked(self, x: Any) -> Any:
        """Refuse: there is no control period."""
        raise ParameterError("this controller was built with dt=None (continuous time); build it with dt to step it")


def method1(
    robot: RobotModel,
    dt: float | None = None,
    *,
    a: ArrayLike = 60.0,
    b: ArrayLike = 5.0,
    p: int = 3,
    q: int = 5,
    alpha: float = 0.1,
    k1: ArrayLike = 15.0,
    k2: ArrayLike = 30.0,
    k3: ArrayLike = 3.0,
    eps: float = 1.0,
    c: ArrayLike = 50.0,
    observer: str | DisturbanceObserver = "momentum",
    scheme: str = "oustaloup",
    semantics: str = "rl",
    band: tuple[float, float] | None = None,
    surface_band: tuple[float, float] | None = None,
    oustaloup_order: int = 5,
    refined: bool = False,
    paper_literal: bool = False,
    torque_limit: ArrayLike | None = None,
    allow_unstable: bool = False,
    name: str = "method1",
    fast: bool = True,
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
    **scheme_options: Any,
) -> SlidingModeController:
    """The paper's method 1, eq. (31): fractional NFTSM surface (12) + tanh super-twisting (16) + NDO (18).

    Args:
        robot: nominal model.
        dt: control period [s]; None builds the continuous-time form only.
        a: surface gain a of eq. (12) (paper: 60), scalar or per joint.
        b: terminal gain b of eq. (12) (paper: 5).
        p: positive odd integer of eq. (12) (paper: 3).
        q: positive odd integer, 1 < q/p < 2 (paper: 5).
        alpha: fractional order, 0 < alpha < 1 (paper: 0.1).
        k1: reaching-law gain of eq. (16) (paper: 15).
        k2: integral gain of eq. (16) (paper: 30).
        k3: linear gain of eq. (16) (paper: 3).
        eps: tanh boundary-layer width (paper: 1, i.e. tanh(s)).
        c: observer gain [1/s] (not in the paper; default 50).
        observer: ``"momentum"``, ``"inverse_inertia"``, ``"none"`` or an observer object.
        scheme: fractional operator realization for sampled data: ``"oustaloup"``, ``"soe"``,
            ``"l1"`` or ``"gl"`` (continuous time always uses Oustaloup filters).
        semantics: ``"rl"`` or ``"caputo"`` initial-value semantics (docs/theory.md).
        band: Oustaloup band of D^(1-alpha) [rad/s] (default: see the module docstring).
        surface_band: Oustaloup band of D^alpha [rad/s].
        oustaloup_order: Oustaloup order N (2N + 1 poles and zeros).
        refined: use FOMCON's refined Oustaloup filter.
        paper_literal: keep the paper's extra sign(e) factor (docs/theory.md, "The paper's typo"); default:
            the correct derivative.
        torque_limit: effort limit [N m] or None.
        allow_unstable: override the sampled-data stability check.
        name: display name.
        fast: run the compiled step assembled from the parts (same numbers); False forces the composed parts.
        friction_compensation: compensate the nominal joint friction (URDF viscous + Coulomb) as a
            feedforward; None (default): when the URDF declares friction.
        friction_feedback: share in [0, 1] of the nominal friction fed back from the measured velocity
            (sampled step; default 0.8, :meth:`~fnftsm.control.Controller.known_terms`).
        **scheme_options: further options of :func:`fnftsm.fractional.derivative` (e.g. ``variant``).
    """
    nv = robot.nv
    if dt is not None:
        dt = positive_scalar("dt", dt, "[s]")
    if not 0.0 < float(alpha) < 1.0:
        raise ParameterError(f"alpha = {alpha!r} must satisfy 0 < alpha < 1 (paper eq. 12); the paper uses 0.1")
    a_max = float(np.max(per_joint("a", a, nv, positive=True, rule="paper eq. (12): a is a positive number")))
    d_a, d_1ma, cont_a, cont_1ma, info = _operators(
        nv, float(alpha), dt, a_max, scheme, semantics, band, surface_band, oustaloup_order, refined, scheme_options
    )
    if d_a is None:
        d_a, d_1ma = _ContinuousOnly(float(alpha), nv), _ContinuousOnly(1.0 - float(alpha), nv)
    surface = FractionalNFTSMSurface(
        nv,
        d_a,
        d_1ma,
        a=a,
        b=b,
        p=p,
        q=q,
        paper_literal=paper_literal,
        cont_alpha=cont_a,
        cont_one_minus_alpha=cont_1ma,
        caputo=(semantics == "caputo"),
    )
    reaching = SuperTwisting(nv, k1, k2, k3, eps=eps)
    ctrl = SlidingModeController(
        robot,
        surface,
        reaching,
        make_observer(observer, nv, c),
        dt=dt,
        torque_limit=torque_limit,
        allow_unstable=allow_unstable,
        name=name,
        fast=fast,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )
    ctrl.operator_params = info  # type: ignore[attr-defined]
    return ctrl


def method3(robot: RobotModel, dt: float | None = None, **kwargs: Any) -> SlidingModeController:
    """The paper's method 3, eq. (33): method 1 without the ``k3 s`` term (the reaching law of [13]).

    Accepts every argument of :func:`method1` except ``k3``.
    """
    if "k3" in kwargs:
        raise ParameterError("method3 has no k3 (eq. 33 drops the k3 s term); use method1(k3=...) instead")
    kwargs.setdefault("name", "method3")
    return method1(robot, dt, k3=0.0, **kwargs)


def method2(
    robot: RobotModel,
    dt: float | None = None,
    *,
    lam: ArrayLike = 0.8,
    gamma: float = 1.5,
    k1: ArrayLike = 15.0,
    k2: ArrayLike = 30.0,
    k3: ArrayLike = 3.0,
    eps: float = 1.0,
    c: ArrayLike = 50.0,
    observer: str | DisturbanceObserver = "momentum",
    torque_limit: ArrayLike | None = None,
    name: str = "method2",
    fast: bool = True,
    friction_compensation: bool | None = None,
    friction_feedback: float = FRICTION_FEEDBACK,
) -> SlidingModeController:
    """The paper's method 2, eq. (32): NFTSM surface (11) + tanh super-twisting (16) + NDO (18).

    Args:
        robot: nominal model.
        dt: control period [s] or None (continuous time).
        lam: lambda of eq. (11) (paper: 0.8).
        gamma: exponent of eq. (11), 1 < gamma < 2 (paper: 1.5).
        k1: reaching-law gain (paper: 15).
        k2: integral gain (paper: 30).
        k3: linear gain (paper: 3).
        eps: tanh boundary-layer width (paper: 1).
        c: observer gain [1/s] (default 50).
        observer: ``"momentum"``, ``"inverse_inertia"``, ``"none"`` or an observer object.
        torque_limit: effort limit [N m] or None.
        name: display name.
        fast: run the compiled step assembled from the parts (same numbers); False forces the composed parts.
        friction_compensation: compensate the nominal joint friction as a feedforward (None: when declared).
        friction_feedback: share in [0, 1] of the nominal friction fed back from the measured velocity.
    """
    nv = robot.nv
    return SlidingModeController(
        robot,
        NFTSMSurface(nv, lam, gamma),
        SuperTwisting(nv, k1, k2, k3, eps=eps),
        make_observer(observer, nv, c),
        dt=dt,
        torque_limit=torque_limit,
        name=name,
        fast=fast,
        friction_compensation=friction_compensation,
        friction_feedback=friction_feedback,
    )

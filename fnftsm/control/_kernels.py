"""The compiled control step of a :class:`~fnftsm.control.SlidingModeController`, assembled from its parts.

Every part that can run compiled hands over a :class:`~fnftsm._compiled.CompiledPart` (its class,
parameter rows, state size); :class:`CompiledLaw` packs them, and one call of :func:`control_step`
per control period runs each part's compiled functions (defined next to its class: the same
operations in the same order as its Python methods) and the control law of
:mod:`fnftsm.control.law`. A part's kind code is the position of its class in :data:`SURFACES`,
:data:`REACHING_LAWS` or :data:`OBSERVERS`. Pinocchio stays outside: M0, C0, G0 are inputs.

Adding a part: see ``docs/develop.md`` ("Add a part and keep it fast").
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from fnftsm._compiled import CompiledPart, compile_kernels, rows
from fnftsm.control.law import control_torque, known_friction_terms
from fnftsm.control.observers import MomentumObserver, NullObserver, momentum_applied, momentum_estimate
from fnftsm.control.reaching import (
    BoundaryLayer,
    NullReaching,
    PowerRate,
    SuperTwisting,
    boundary_layer_value,
    power_rate_value,
    super_twisting_advance,
    super_twisting_value,
)
from fnftsm.control.surfaces import (
    FractionalNFTSMSurface,
    LinearSurface,
    NFTSMSurface,
    PDSurface,
    fractional_surface_control,
    fractional_surface_value,
    linear_surface_control,
    linear_surface_value,
    nftsm_surface_control,
    nftsm_surface_value,
    pd_surface_advance,
    pd_surface_control,
    pd_surface_value,
)
from fnftsm.fractional.oustaloup import OustaloupOperator

FloatArray = NDArray[np.float64]
compile_kernels()  # the parts' compiled functions and the law, called from control_step

#: The parts with compiled functions; a part's kind code is the position of its class in its tuple.
SURFACES = (LinearSurface, NFTSMSurface, FractionalNFTSMSurface, PDSurface)
REACHING_LAWS = (SuperTwisting, BoundaryLayer, PowerRate, NullReaching)
OBSERVERS = (NullObserver, MomentumObserver)
_LINEAR, _NFTSM, _FRACTIONAL, _PD = (
    SURFACES.index(c) for c in (LinearSurface, NFTSMSurface, FractionalNFTSMSurface, PDSurface)
)
_TWISTING, _LAYER, _POWER = (REACHING_LAWS.index(c) for c in (SuperTwisting, BoundaryLayer, PowerRate))
_MOMENTUM = OBSERVERS.index(MomentumObserver)

# Layout of the integer array ``layout`` (see CompiledLaw): the kinds, then the first rows of the blocks of
# the work array W (nv columns): parameters (surface, reaching law, observer, limit, dt, friction),
# states (surface, reaching law, observer), the output rows, the effective inertia.
K_SURFACE, K_REACHING, K_OBSERVER, K_LIMIT, K_FRICTION = 0, 1, 2, 3, 4
K_P_REACHING, K_P_OBSERVER, K_P_LIMIT, K_P_DT, K_P_FRICTION = 5, 6, 7, 8, 9
K_S_SURFACE, K_S_REACHING, K_S_OBSERVER, K_OUT, K_INERTIA = 10, 11, 12, 13, 14
N_LAYOUT = 15
#: Output rows (from layout[K_OUT]): the applied torque, then the signals tau_cmd, tau_hat, s, u and the surface's own.
OUT_TAU, OUT_TAU_CMD, OUT_TAU_HAT, OUT_S, OUT_U, OUT_SURFACE = 0, 1, 2, 3, 4, 5
N_SURFACE_SIGNALS = 2
# Scratch rows after them (no allocation per step): e, de, R, the known torque G0 (+ the known friction)
_E, _DE, _R, _KNOWN = 7, 8, 9, 10
N_OUT = 11


@numba.njit(cache=True)
def control_step(
    layout: Any,
    x_ref: Any,
    x: Any,
    v_ref: Any,
    a_ref: Any,
    v: Any,
    M0: Any,
    C0: Any,
    G0: Any,
    W: Any,
    op_alpha: Any,
    op_1ma: Any,
) -> None:  # pragma: no cover
    """One control period of SlidingModeController._step: e = x_ref - x, de = v_ref - v; writes W's output rows.

    ``M0`` and ``G0`` are the nominal model's; with the known friction on (``layout[K_FRICTION]``)
    :func:`~fnftsm.control.law.known_friction_terms` makes the effective inertia and the known
    torque, as ``Controller.known_terms`` does on the composed path; otherwise they are copies of M0
    and G0. ``W``: parameters, states, outputs (rows from the offsets in ``layout``; one array: a
    numba call costs mostly its arguments). ``op_alpha``, ``op_1ma``: the fractional surface's
    operators (``OustaloupOperator.compiled_form().arrays``).
    """
    nv = v.shape[0]
    o = layout[K_OUT]
    e, de, R, known = W[o + _E], W[o + _DE], W[o + _R], W[o + _KNOWN]
    for j in range(nv):
        e[j] = x_ref[j] - x[j]
        de[j] = v_ref[j] - v[j]
    sk, rk, ok = layout[K_SURFACE], layout[K_REACHING], layout[K_OBSERVER]
    ps = W[0 : layout[K_P_REACHING]]
    pr = W[layout[K_P_REACHING] : layout[K_P_OBSERVER]]
    po = W[layout[K_P_OBSERVER] : layout[K_P_LIMIT]]
    ss = W[layout[K_S_SURFACE] : layout[K_S_REACHING]]
    sr = W[layout[K_S_REACHING] : layout[K_S_OBSERVER]]
    so = W[layout[K_S_OBSERVER] : o]
    Mk = W[layout[K_INERTIA] : layout[K_INERTIA] + nv]
    dt = W[layout[K_P_DT], 0]
    if layout[K_FRICTION] != 0:
        pf = layout[K_P_FRICTION]
        known_friction_terms(M0, G0, v, v_ref, a_ref, dt, W[pf + 3, 0], W[pf], W[pf + 1], W[pf + 2, 0], Mk, known)
    else:
        for i in range(nv):
            known[i] = G0[i]
            for j in range(nv):
                Mk[i, j] = M0[i, j]
    s, u, tau_hat = W[o + OUT_S], W[o + OUT_U], W[o + OUT_TAU_HAT]
    # the surface's s
    if sk == _LINEAR:
        linear_surface_value(ps, e, de, s)
    elif sk == _NFTSM:
        nftsm_surface_value(ps, e, de, s)
    elif sk == _FRACTIONAL:
        fractional_surface_value(ps, ss, e, s, W[o + OUT_SURFACE], op_alpha)
    elif sk == _PD:
        pd_surface_value(ps, ss, e, de, s)
    # the reaching law's R(s)
    if rk == _TWISTING:
        super_twisting_value(pr, sr, s, R)
    elif rk == _LAYER:
        boundary_layer_value(pr, s, R)
    elif rk == _POWER:
        power_rate_value(pr, s, R)
    else:
        R[:] = 0.0
    # the surface's correction u
    if sk == _LINEAR:
        linear_surface_control(ps, de, R, u)
    elif sk == _NFTSM:
        nftsm_surface_control(ps, de, R, u)
    elif sk == _FRACTIONAL:
        fractional_surface_control(ps, ss, e, de, R, u, W[o + OUT_SURFACE + 1], op_1ma)
    elif sk == _PD:
        pd_surface_control(ps, ss, e, de, R, u)
    # the observer's tau_hat, the law, the limit
    if ok == _MOMENTUM:
        momentum_estimate(po, so, Mk, C0, known, v, tau_hat)
    else:
        tau_hat[:] = 0.0
    tau_cmd, tau = W[o + OUT_TAU_CMD], W[o + OUT_TAU]
    control_torque(Mk, C0, known, v, a_ref, u, tau_hat, tau_cmd)
    if layout[K_LIMIT] != 0:
        lim = W[layout[K_P_LIMIT]]
        for j in range(nv):
            tau[j] = min(max(tau_cmd[j], -lim[j]), lim[j])
    else:
        tau[:] = tau_cmd
    # the states advance over the coming period
    if ok == _MOMENTUM:
        momentum_applied(so, tau)
    if rk == _TWISTING:
        super_twisting_advance(pr, sr, dt)
    if sk == _PD:
        pd_surface_advance(ss, e, dt)


def _kind(table: tuple[type, ...], form: CompiledPart) -> int:
    return table.index(form.owner)


class CompiledLaw:
    """The packed compiled forms of one controller's parts (build with :func:`compiled_law_for`)."""

    def __init__(self, ctrl: Any, surface: CompiledPart, reaching: CompiledPart, observer: CompiledPart) -> None:
        nv = ctrl.nv
        self.ctrl = ctrl
        damping, coulomb, vc = ctrl._friction_parameters
        friction = rows(nv, damping, coulomb, vc, ctrl.friction_feedback)
        params = [surface.params, reaching.params, observer.params, np.zeros((1, nv)), np.full((1, nv), ctrl.dt)]
        sizes = [b.shape[0] for b in [*params, friction]]
        sizes += [surface.state_rows, reaching.state_rows, observer.state_rows, N_OUT, nv]
        starts = np.cumsum([0, *sizes])
        self.W = np.zeros((starts[-1], nv))
        self.W[: starts[6]] = np.vstack([*params, friction])
        self.S = self.W[starts[6] : starts[9]]
        self.out = self.W[starts[9] : starts[10]]
        k = np.zeros(N_LAYOUT, dtype=np.int64)
        k[K_SURFACE], k[K_REACHING] = _kind(SURFACES, surface), _kind(REACHING_LAWS, reaching)
        k[K_OBSERVER] = _kind(OBSERVERS, observer)
        k[K_P_REACHING], k[K_P_OBSERVER], k[K_P_LIMIT], k[K_P_DT], k[K_P_FRICTION] = starts[1:6]
        k[K_S_SURFACE], k[K_S_REACHING], k[K_S_OBSERVER], k[K_OUT], k[K_INERTIA] = starts[6:11]
        self.layout = k
        self._friction: Any = None  # the friction switch last written into layout
        self._lim: Any = False  # the limit last written into W (None is a valid limit)
        if surface.owner is FractionalNFTSMSurface:
            self.ops = tuple(op.arrays for op in surface.arrays)
        else:
            rest = (np.zeros((3, 1)), np.zeros((1, nv)), np.zeros(nv), np.zeros(1, dtype=np.int64))
            self.ops = (rest, rest)
        self.tau = self.out[OUT_TAU]
        names = ctrl.signal_names
        where = {"tau_cmd": OUT_TAU_CMD, "tau_hat": OUT_TAU_HAT, "s": OUT_S, "u": OUT_U}
        where.update({n_: OUT_SURFACE + i for i, n_ in enumerate(ctrl.surface.signal_names)})
        order = [where[n_] for n_ in names]
        # the signal rows of `out` in signal_names order, contiguous (a view when they already are)
        self._order = order
        contiguous = order == list(range(order[0], order[-1] + 1))
        #: the signal rows (a view of the output buffer when contiguous, refreshed by every step)
        self.signal_view = self.out[order[0] : order[-1] + 1] if contiguous else None
        self.signal_views = {n_: self.out[r] for n_, r in zip(names, order, strict=True)}

    def reset(self) -> None:
        """Zero the state (the operators are reset by their surface)."""
        self.S[:] = 0.0

    def signal_values(self) -> FloatArray:
        """The signal rows of the last step (a view of the output buffer when contiguous)."""
        if self.signal_view is not None:
            return self.signal_view
        return self.out[self._order]

    def step(
        self, x_ref: FloatArray, x: FloatArray, ref: Any, v: FloatArray, M0: Any, C0: Any, G0: Any, lim: Any
    ) -> Any:
        """One control period: the applied torque (a buffer overwritten by the next step)."""
        if lim is not self._lim:  # the limit changes between runs, not between steps
            self._lim = lim
            if lim is not None:
                self.W[self.layout[K_P_LIMIT]] = lim
            self.layout[K_LIMIT] = 0 if lim is None else 1
        friction = self.ctrl.friction_compensation
        if friction is not self._friction:
            self._friction = friction
            self.layout[K_FRICTION] = 1 if friction else 0
        op_alpha, op_1ma = self.ops
        control_step(self.layout, x_ref, x, ref[1], ref[2], v, M0, C0, G0, self.W, op_alpha, op_1ma)
        return self.tau


def compiled_law_for(ctrl: Any) -> tuple[CompiledLaw | None, str]:
    """The compiled law of ``ctrl`` and why, or (None, the reason it runs the composed parts)."""
    if ctrl.dt is None:
        return None, "continuous-time controller (dt=None)"
    forms = []
    parts = (("surface", ctrl.surface, SURFACES), ("reaching law", ctrl.reaching, REACHING_LAWS))
    for what, part, table in (*parts, ("observer", ctrl.observer, OBSERVERS)):
        form = part.compiled_form(float(ctrl.dt))
        if form is None or form.owner not in table:
            return None, f"the {what} {type(part).__name__} has no compiled form (or overrides its behaviour)"
        forms.append(form)
    surface = forms[0]
    if surface.owner is FractionalNFTSMSurface:
        if any(op is None or op.owner is not OustaloupOperator for op in surface.arrays):
            return None, "a fractional operator of the surface has no compiled form"
    if len(ctrl.surface.signal_names) > N_SURFACE_SIGNALS:
        return None, f"the surface has more than {N_SURFACE_SIGNALS} signals of its own"
    return CompiledLaw(ctrl, *forms), "every part has a compiled form"

"""The compiled control step of a :class:`~fnftsm.control.SlidingModeController`, assembled from its parts.

Every part that can run compiled hands over a :class:`~fnftsm._compiled.CompiledPart` (kind code,
parameters, state size); :class:`CompiledLaw` packs them and one call of :func:`control_step` per
control period runs, for each part, the compiled function of its kind: the same operations in
the same order as the part's Python methods (the tests compare both paths to 1e-12 on every
combination). A part without a compiled form keeps the whole controller on the composed path.
The functions are at module level so that numba's on-disk cache finds them in the next process.
Pinocchio stays outside: M0, C0, G0 are inputs.

Adding a part: see ``docs/develop.md`` ("Add a part and keep it fast").
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from fnftsm import _compiled as kinds_
from fnftsm._compiled import CompiledPart

FloatArray = NDArray[np.float64]

# Kind codes as literals: numba's cache does not see constants of other modules change, so they are
# mirrored here and checked against fnftsm._compiled at import.
_S_LINEAR, _S_NFTSM, _S_FRACTIONAL = 1, 2, 3
_R_ST, _R_BL, _R_POWER = 1, 2, 3
_O_NONE, _O_MOMENTUM = 1, 2
_OP_OUSTALOUP = 1
if (_S_LINEAR, _S_NFTSM, _S_FRACTIONAL, _R_ST, _R_BL, _R_POWER, _O_NONE, _O_MOMENTUM, _OP_OUSTALOUP) != (
    kinds_.SURFACE_LINEAR,
    kinds_.SURFACE_NFTSM,
    kinds_.SURFACE_FRACTIONAL,
    kinds_.REACHING_SUPER_TWISTING,
    kinds_.REACHING_BOUNDARY_LAYER,
    kinds_.REACHING_POWER_RATE,
    kinds_.OBSERVER_NONE,
    kinds_.OBSERVER_MOMENTUM,
    kinds_.OPERATOR_OUSTALOUP,
):  # pragma: no cover - a development error
    raise ImportError("fnftsm.control._kernels: kind codes differ from fnftsm._compiled; update both")

_FLUSH_EVERY = 4096  # as OustaloupOperator: zero subnormal states every 4096 samples
_TINY = 1e-290

# Layout of the integer array ``kinds`` (see CompiledLaw)
K_SURFACE, K_REACHING, K_OBSERVER, K_OPERATOR, K_LIMIT = 0, 1, 2, 3, 4
K_P_REACHING, K_P_OBSERVER, K_S_REACHING, K_S_OBSERVER = 5, 6, 7, 8
K_P_LIMIT, K_P_DT = 11, 12
K_FRICTION, K_P_FRICTION = 13, 14  # known friction on (1) / off (0); its rows: damping, coulomb, [vc], [beta]
N_KINDS = 15
#: Rows of the output: the applied torque, then the signals in SlidingModeController.signal_names order.
OUT_TAU, OUT_TAU_CMD, OUT_TAU_HAT, OUT_S, OUT_U, OUT_DALPHA_E, OUT_BRACKET = 0, 1, 2, 3, 4, 5, 6
# Scratch rows after them (no allocation per step): e, de, |e| power, R, phi, a_ref + u, two products and the
# known torque G0 (+ the known friction)
_E, _DE, _PW, _R, _PHI, _AU, _W1, _W2, _KN = 7, 8, 9, 10, 11, 12, 13, 14, 15
N_OUT = 16


@numba.njit(cache=True)
def _matvec(M: Any, x: Any, y: Any) -> None:  # pragma: no cover
    # y = M x (small matrices: a loop beats a BLAS call)
    n = x.shape[0]
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * x[j]
        y[i] = acc


@numba.njit(cache=True)
def _vecmat(x: Any, M: Any, y: Any) -> None:  # pragma: no cover
    # y = x^T M
    n = x.shape[0]
    for j in range(M.shape[1]):
        acc = 0.0
        for i in range(n):
            acc += x[i] * M[i, j]
        y[j] = acc


# ---------------------------------------------------------------- fractional operators
@numba.njit(cache=True)
def oustaloup_step(coef: Any, buf: Any, x0: Any, x: Any, n: int, y: Any) -> None:  # pragma: no cover
    """OustaloupOperator.step_unchecked: z <- e z + u_(n-1), the new input row, y = weights . buffer.

    coef rows: decay e (n_states, padded), weights (n_states + 1), [rl flag]; buf: the operator's
    buffer (n_states + 1, channels), x0 its Caputo offset.
    """
    ns = buf.shape[0] - 1
    ch = buf.shape[1]
    if n > 0:
        for i in range(ns):
            d = coef[0, i]
            for j in range(ch):
                buf[i, j] = buf[i, j] * d + buf[ns, j]
        if n % _FLUSH_EVERY == 0:
            for i in range(ns):
                for j in range(ch):
                    if abs(buf[i, j]) < _TINY:
                        buf[i, j] = 0.0
    rl = coef[2, 0] != 0.0
    for j in range(ch):
        if rl:
            buf[ns, j] = x[j]
        else:
            if n == 0:
                x0[j] = x[j]
            buf[ns, j] = x[j] - x0[j]
    for j in range(ch):
        acc = 0.0
        for i in range(ns + 1):
            acc += coef[1, i] * buf[i, j]
        y[j] = acc


@numba.njit(cache=True)
def operator_step(kind: int, coef: Any, buf: Any, x0: Any, x: Any, n: int, y: Any) -> None:  # pragma: no cover
    """Dispatch on the operator's kind."""
    if kind == _OP_OUSTALOUP:
        oustaloup_step(coef, buf, x0, x, n, y)


# ---------------------------------------------------------------- reaching laws: R(s), then advance over dt
@numba.njit(cache=True)
def reaching_value(kind: int, P: Any, p: int, S: Any, r: int, s: Any, R: Any, phi: Any) -> None:  # pragma: no cover
    """R(s) of the law of this kind (params from row p of P, state from row r of S); phi kept for advance."""
    nv = s.shape[0]
    if kind == _R_ST:  # SuperTwisting: rows k1, k2, k3, eps, smooth; state: the integral
        for j in range(nv):
            eps = P[p + 3, j]
            if P[p + 4, j] != 0.0:
                ph = np.tanh(s[j]) if eps == 1.0 else np.tanh(s[j] / eps)
            else:
                ph = np.sign(s[j])
            phi[j] = ph
            R[j] = (P[p, j] * np.sqrt(abs(s[j]))) * ph + (S[r, j] + P[p + 2, j] * s[j])
    elif kind == _R_BL:  # BoundaryLayer: rows k, phi, eta
        for j in range(nv):
            R[j] = P[p, j] * min(max(s[j] / P[p + 1, j], -1.0), 1.0) + P[p + 2, j] * s[j]
    elif kind == _R_POWER:  # PowerRate: rows k, rho, eta
        for j in range(nv):
            R[j] = P[p, j] * abs(s[j]) ** P[p + 1, j] * np.sign(s[j]) + P[p + 2, j] * s[j]


@numba.njit(cache=True)
def reaching_advance(kind: int, P: Any, p: int, S: Any, r: int, phi: Any, dt: float) -> None:  # pragma: no cover
    """Advance the law's state over one period (ReachingLaw.advance)."""
    if kind == _R_ST:
        for j in range(phi.shape[0]):
            S[r, j] = S[r, j] + (dt * P[p + 1, j]) * phi[j]


# ---------------------------------------------------------------- surfaces: s(e, de), then u(e, de, R)
@numba.njit(cache=True)
def surface_value(
    kind: int, P: Any, e: Any, de: Any, pw: Any, s: Any, da: Any, opk: int, ca: Any, ba: Any, xa: Any, n: int
) -> None:  # pragma: no cover
    """S of the surface of this kind (params from row 0 of P); the fractional one steps D^alpha into da."""
    nv = e.shape[0]
    if kind == _S_LINEAR:  # rows lam
        for j in range(nv):
            s[j] = de[j] + P[0, j] * e[j]
    elif kind == _S_NFTSM:  # rows lam, gamma
        for j in range(nv):
            s[j] = e[j] + P[0, j] * abs(de[j]) ** P[1, j] * np.sign(de[j])
    elif kind == _S_FRACTIONAL:  # rows a, b, q/p, paper_literal
        operator_step(opk, ca, ba, xa, e, n, da)
        for j in range(nv):
            pw[j] = P[1, j] * abs(e[j]) ** (P[2, j] - 1.0)
            s[j] = da[j] + (P[0, j] + pw[j]) * e[j]


@numba.njit(cache=True)
def surface_control(
    kind: int, P: Any, e: Any, de: Any, pw: Any, R: Any, u: Any, br: Any, opk: int, cb: Any, bb: Any, xb: Any, n: int
) -> None:  # pragma: no cover
    """U of the surface of this kind; the fractional one steps D^(1-alpha) on the bracket br."""
    nv = e.shape[0]
    if kind == _S_LINEAR:
        for j in range(nv):
            u[j] = R[j] + P[0, j] * de[j]
    elif kind == _S_NFTSM:
        for j in range(nv):
            u[j] = abs(de[j]) ** (2.0 - P[1, j]) * np.sign(de[j]) / (P[0, j] * P[1, j]) + R[j]
    elif kind == _S_FRACTIONAL:
        for j in range(nv):
            if P[3, j] != 0.0:
                br[j] = R[j] + (P[0, j] + P[2, j] * pw[j] * np.sign(e[j])) * de[j]
            else:
                br[j] = R[j] + (P[0, j] + P[2, j] * pw[j]) * de[j]
        operator_step(opk, cb, bb, xb, br, n, u)


# ---------------------------------------------------------------- observers
@numba.njit(cache=True)
def observer_estimate(
    kind: int, P: Any, p: int, S: Any, r: int, M0: Any, C0: Any, G0: Any, v: Any, th: Any, mom: Any, ctvg: Any
) -> None:  # pragma: no cover
    """tau_hat of the observer of this kind (MomentumObserver.estimate); keeps p and C0^T v - G0 in rows r+1, r+2."""
    nv = v.shape[0]
    if kind == _O_MOMENTUM:  # rows e^(-c h), (1 - e^(-c h)) / h, (1 - e^(-c h)) / 2; state tau_hat, p, ctvg, tau, seen
        _matvec(M0, v, mom)
        _vecmat(v, C0, ctvg)
        for j in range(nv):
            ctvg[j] = ctvg[j] - G0[j]
        if S[r + 4, 0] != 0.0:
            for j in range(nv):
                S[r, j] = (
                    P[p, j] * S[r, j]
                    + P[p + 1, j] * (mom[j] - S[r + 1, j])
                    - P[p + 2, j] * (ctvg[j] + S[r + 2, j])
                    - ((1.0 - P[p, j]) * S[r + 3, j])
                )
        for j in range(nv):
            th[j] = S[r, j]
            S[r + 5, j] = mom[j]  # pending until applied()
            S[r + 6, j] = ctvg[j]
    else:
        for j in range(nv):
            th[j] = 0.0


@numba.njit(cache=True)
def observer_applied(kind: int, S: Any, r: int, tau: Any) -> None:  # pragma: no cover
    """Record the applied torque and this sample's momentum terms (MomentumObserver.applied)."""
    if kind == _O_MOMENTUM:
        for j in range(tau.shape[0]):
            S[r + 1, j] = S[r + 5, j]
            S[r + 2, j] = S[r + 6, j]
            S[r + 3, j] = tau[j]
            S[r + 4, j] = 1.0


# ---------------------------------------------------------------- the composed step
@numba.njit(cache=True)
def control_step(
    kinds: Any,
    x_ref: Any,
    x: Any,
    v_ref: Any,
    a_ref: Any,
    v: Any,
    M0: Any,
    C0: Any,
    G0: Any,
    P: Any,
    S: Any,
    ca: Any,
    ba: Any,
    xa: Any,
    na: Any,
    cb: Any,
    bb: Any,
    xb: Any,
    nb: Any,
    out: Any,
    Mk: Any,
) -> None:  # pragma: no cover
    """One control period of SlidingModeController._step: e = x_ref - x, de = v_ref - v; writes ``out``.

    ``M0`` and ``G0`` are the nominal model's; with the known friction on (``kinds[K_FRICTION]``)
    :func:`known_friction_terms` makes the effective inertia (into ``Mk``) and the known torque, as
    ``Controller.known_terms`` does on the composed path; otherwise ``Mk`` and the known torque are
    copies of M0 and G0.
    """
    nv = v.shape[0]
    e, de, pw, R, phi = out[_E], out[_DE], out[_PW], out[_R], out[_PHI]
    for j in range(nv):
        e[j] = x_ref[j] - x[j]
        de[j] = v_ref[j] - v[j]
    sk, rk, ok, opk = kinds[K_SURFACE], kinds[K_REACHING], kinds[K_OBSERVER], kinds[K_OPERATOR]
    pr, po, sr, so = kinds[K_P_REACHING], kinds[K_P_OBSERVER], kinds[K_S_REACHING], kinds[K_S_OBSERVER]
    dt = P[kinds[K_P_DT], 0]
    gk = out[_KN]
    if kinds[K_FRICTION] != 0:
        pf = kinds[K_P_FRICTION]
        known_friction_terms(M0, G0, v, v_ref, a_ref, dt, P[pf + 3, 0], P[pf], P[pf + 1], P[pf + 2, 0], Mk, gk)
    else:
        for i in range(nv):
            gk[i] = G0[i]
            for j in range(nv):
                Mk[i, j] = M0[i, j]
    s = out[OUT_S]
    surface_value(sk, P, e, de, pw, s, out[OUT_DALPHA_E], opk, ca, ba, xa, na[0])
    reaching_value(rk, P, pr, S, sr, s, R, phi)
    u = out[OUT_U]
    surface_control(sk, P, e, de, pw, R, u, out[OUT_BRACKET], opk, cb, bb, xb, nb[0])
    if sk == _S_FRACTIONAL:  # the operators' own sample counts
        na[0] += 1
        nb[0] += 1
    th = out[OUT_TAU_HAT]
    m, cv = out[_W1], out[_W2]
    observer_estimate(ok, P, po, S, so, Mk, C0, gk, v, th, m, cv)
    au = out[_AU]
    for j in range(nv):
        au[j] = a_ref[j] + u[j]
    _matvec(Mk, au, m)
    _matvec(C0, v, cv)
    use_lim = kinds[K_LIMIT] != 0
    lim = P[kinds[K_P_LIMIT]]
    for j in range(nv):
        tc = m[j] + ((cv[j] + gk[j]) - th[j])
        out[OUT_TAU_CMD, j] = tc
        out[OUT_TAU, j] = min(max(tc, -lim[j]), lim[j]) if use_lim else tc
    observer_applied(ok, S, so, out[OUT_TAU])
    reaching_advance(rk, P, pr, S, sr, phi, dt)


_OBSERVER_STATE_ROWS = 7  # tau_hat, p_prev, ctvg_prev, tau_prev, seen, p pending, ctvg pending


class CompiledLaw:
    """The packed compiled forms of one controller's parts (build with :func:`compiled_law_for`)."""

    def __init__(
        self,
        ctrl: Any,
        surface: CompiledPart,
        reaching: CompiledPart,
        observer: CompiledPart,
        operators: tuple[CompiledPart, CompiledPart] | None,
    ) -> None:
        nv = ctrl.nv
        self.ctrl = ctrl
        damping, coulomb, vc = ctrl._friction_parameters
        friction = kinds_.rows(nv, damping, coulomb, vc, ctrl.friction_feedback)
        blocks = [surface.params, reaching.params, observer.params, np.zeros((1, nv)), np.full((1, nv), ctrl.dt)]
        blocks.append(friction)
        offsets = np.cumsum([0] + [b.shape[0] for b in blocks])
        self.P = np.ascontiguousarray(np.vstack(blocks))
        sr, so = 0, reaching.state_rows
        self.S = np.zeros((reaching.state_rows + max(observer.state_rows, 1), nv))
        k = np.zeros(N_KINDS, dtype=np.int64)
        k[K_SURFACE], k[K_REACHING], k[K_OBSERVER] = surface.kind, reaching.kind, observer.kind
        k[K_P_REACHING], k[K_P_OBSERVER], k[K_P_LIMIT], k[K_P_DT] = offsets[1], offsets[2], offsets[3], offsets[4]
        k[K_S_REACHING], k[K_S_OBSERVER] = sr, so
        k[K_P_FRICTION] = offsets[5]
        self.kinds = k
        self._friction: Any = None  # the friction switch last written into kinds
        self.Mk = np.zeros((nv, nv))  # the effective inertia of the step
        self._lim: Any = False  # the limit last written into P (None is a valid limit)
        if operators is None:
            dummy = (np.zeros((3, 1)), np.zeros((1, nv)), np.zeros(nv), np.zeros(1, dtype=np.int64))
            self.ops: tuple[Any, ...] = dummy + dummy
        else:
            a, b = operators
            k[K_OPERATOR] = a.kind
            self.ops = tuple(a.arrays) + tuple(b.arrays)
        self.out = np.zeros((N_OUT, nv))
        self.tau = self.out[OUT_TAU]
        names = ctrl.signal_names
        rows = {"tau_cmd": OUT_TAU_CMD, "tau_hat": OUT_TAU_HAT, "s": OUT_S, "u": OUT_U}
        rows.update(dalpha_e=OUT_DALPHA_E, bracket=OUT_BRACKET)
        order = [rows[n_] for n_ in names]
        # the signal rows of `out` in signal_names order, contiguous (a view when they already are)
        self._sig_slice = slice(order[0], order[-1] + 1) if order == list(range(order[0], order[-1] + 1)) else None
        self._order = order
        #: the signal rows (a view of the output buffer when contiguous, refreshed by every step)
        self.signal_view = self.out[self._sig_slice] if self._sig_slice is not None else None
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
                self.P[self.kinds[K_P_LIMIT]] = lim
            self.kinds[K_LIMIT] = 0 if lim is None else 1
        friction = self.ctrl.friction_compensation
        if friction is not self._friction:
            self._friction = friction
            self.kinds[K_FRICTION] = 1 if friction else 0
        ca, ba, xa, na, cb, bb, xb, nb = self.ops
        control_step(
            self.kinds,
            x_ref,
            x,
            ref[1],
            ref[2],
            v,
            M0,
            C0,
            G0,
            self.P,
            self.S,
            ca,
            ba,
            xa,
            na,
            cb,
            bb,
            xb,
            nb,
            self.out,
            self.Mk,
        )
        return self.tau


def compiled_law_for(ctrl: Any) -> tuple[CompiledLaw | None, str]:
    """The compiled law of ``ctrl`` and why, or (None, the reason it runs the composed parts)."""
    if ctrl.dt is None:
        return None, "continuous-time controller (dt=None)"
    dt = float(ctrl.dt)
    forms = []
    for what, part in (("surface", ctrl.surface), ("reaching law", ctrl.reaching), ("observer", ctrl.observer)):
        form = part.compiled_form(dt)
        if form is None:
            return None, f"the {what} {type(part).__name__} has no compiled form (or overrides its behaviour)"
        forms.append(form)
    surface, reaching, observer = forms
    operators = None
    if surface.kind == _S_FRACTIONAL:
        fa, fb = surface.arrays
        if fa is None or fb is None:
            return None, "a fractional operator of the surface has no compiled form"
        if fa.kind != fb.kind:
            return None, "the surface's two fractional operators are of different kinds"
        operators = (fa, fb)
    if observer.kind == _O_MOMENTUM and observer.state_rows != _OBSERVER_STATE_ROWS:  # pragma: no cover
        raise RuntimeError("momentum observer state layout mismatch")
    return CompiledLaw(ctrl, surface, reaching, observer, operators), "every part has a compiled form"


@numba.njit(cache=True)
def known_friction_terms(
    M0: NDArray[np.float64],
    G0: NDArray[np.float64],
    v: NDArray[np.float64],
    v_ref: NDArray[np.float64],
    a_ref: NDArray[np.float64],
    dt: float,
    beta: float,
    damping: NDArray[np.float64],
    coulomb: NDArray[np.float64],
    vc: float,
    M_out: NDArray[np.float64],
    known_out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """:meth:`fnftsm.control.Controller.known_terms` in one compiled call (writes M_out, known_out).

    ``F0(x) = damping x + coulomb tanh(x / vc)``; ``known = G0 + F0(v_ref) + beta (F0(v) - F0(v_ref))``;
    ``M = M0 + beta dt diag(S)`` with S the secant slope of F0 from v to ``v_ref + dt a_ref`` (the
    tangent where the two velocities coincide to 1e-6 vc).
    """
    n = v.shape[0]
    for i in range(n):
        for j in range(n):
            M_out[i, j] = M0[i, j]
    for i in range(n):
        f_v = damping[i] * v[i] + coulomb[i] * np.tanh(v[i] / vc)
        f_ref = damping[i] * v_ref[i] + coulomb[i] * np.tanh(v_ref[i] / vc)
        known_out[i] = G0[i] + f_ref + beta * (f_v - f_ref)
        w = v_ref[i] + dt * a_ref[i] - v[i]
        if abs(w) <= 1e-6 * vc:
            th = np.tanh(v[i] / vc)
            slope = damping[i] + coulomb[i] / vc * (1.0 - th * th)
        else:
            x = v[i] + w
            slope = (damping[i] * x + coulomb[i] * np.tanh(x / vc) - f_v) / w
        M_out[i, i] += beta * dt * slope

"""A compiled fast path for the paper's method (numba), used when numba is installed.

One call per control period computes, for a :class:`~fnftsm.control.SlidingModeController` made of
a :class:`~fnftsm.control.FractionalNFTSMSurface` on two Oustaloup operators, the tanh
:class:`~fnftsm.control.SuperTwisting` law and the :class:`~fnftsm.control.MomentumObserver` (or no
observer) exactly what the composed parts compute (a test checks the two paths agree to 1e-12):
eqs. (12), (16) and (28) with the operators' first-order-hold update and the observer's momentum
update. It exists because the composed parts cost ~60 small numpy calls per step (~27 us on the
paper's arm) where the arithmetic needs ~1 us. Pinocchio stays outside (M0, C0, G0 are inputs).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_FLUSH_EVERY = 4096
_TINY = 1e-290


# The kernels live at module level so that numba's on-disk cache finds them again in the next process
# (a jitted closure over another dispatcher gets a new cache key in every process).
@numba.njit(cache=True)
def op_step(buf: Any, decay: Any, weights: Any, x: Any, x0: Any, rl: bool, n: int) -> Any:  # pragma: no cover
    ns = buf.shape[0] - 1
    y = np.empty(buf.shape[1])
    for j in range(buf.shape[1]):
        if n > 0:
            u_prev = buf[ns, j]
            for i in range(ns):
                buf[i, j] = buf[i, j] * decay[i] + u_prev
        if rl:
            buf[ns, j] = x[j]
        else:
            if n == 0:
                x0[j] = x[j]
            buf[ns, j] = x[j] - x0[j]
        acc = 0.0
        for i in range(ns + 1):
            acc += weights[i] * buf[i, j]
        y[j] = acc
    return y

@numba.njit(cache=True)
def kernel(  # pragma: no cover - compiled
    e: Any,
    de: Any,
    a_ref: Any,
    M0: Any,
    C0: Any,
    G0: Any,
    v: Any,
    bufa: Any,
    deca: Any,
    wa: Any,
    x0a: Any,
    bufb: Any,
    decb: Any,
    wb: Any,
    x0b: Any,
    P: Any,
    sc: Any,
    S: Any,
    n: int,
    have_prev: bool,
) -> Any:
    # P rows: a, b, k1, k3, k2 dt, e^{-ch}, (1 - e^{-ch}) / h, (1 - e^{-ch}) / 2, limit
    # sc: q/p, eps, paper_literal, observer on, limit on, RL semantics
    # S rows: integral, tau_hat, p_prev, (C0^T v - G0)_prev, tau_prev
    nv = e.shape[0]
    ratio, eps = sc[0], sc[1]
    literal, obs_on, use_lim, rl = sc[2] != 0.0, sc[3] != 0.0, sc[4] != 0.0, sc[5] != 0.0
    out = np.empty((6, nv))  # tau, tau_cmd, s, D^alpha e, bracket, u
    da = op_step(bufa, deca, wa, e, x0a, rl, n)
    br = np.empty(nv)
    for j in range(nv):
        pw = P[1, j] * abs(e[j]) ** (ratio - 1.0)
        s = da[j] + (P[0, j] + pw) * e[j]
        phi = np.tanh(s / eps)
        reach = (P[2, j] * np.sqrt(abs(s))) * phi + (S[0, j] + P[3, j] * s)
        term = ratio * pw
        if literal:
            term = term * np.sign(e[j])
        br[j] = reach + (P[0, j] + term) * de[j]
        S[0, j] += P[4, j] * phi
        out[2, j] = s
        out[3, j] = da[j]
        out[4, j] = br[j]
    u = op_step(bufb, decb, wb, br, x0b, rl, n)
    p = M0 @ v
    ctvg = v @ C0 - G0
    if obs_on and have_prev:
        for j in range(nv):
            S[1, j] = (
                P[5, j] * S[1, j]
                + P[6, j] * (p[j] - S[2, j])
                - P[7, j] * (ctvg[j] + S[3, j])
                - (1.0 - P[5, j]) * S[4, j]
            )
    tau_cmd = M0 @ (a_ref + u) + (C0 @ v + G0 - S[1])
    for j in range(nv):
        t = tau_cmd[j]
        if use_lim:
            t = min(max(t, -P[8, j]), P[8, j])
        out[0, j] = t
        out[1, j] = tau_cmd[j]
        out[5, j] = u[j]
        S[2, j] = p[j]
        S[3, j] = ctvg[j]
        S[4, j] = t
    return out



class FusedStep:
    """The compiled step of one controller; build with :func:`fused_step_for`."""

    def __init__(self, ctrl: Any, kernel: Any) -> None:
        from fnftsm.control.observers import MomentumObserver

        s, r, o = ctrl.surface, ctrl.reaching, ctrl.observer
        self.kernel = kernel
        self.ctrl = ctrl
        self.da, self.db = s.d_alpha, s.d_1ma
        nv, dt = ctrl.nv, float(ctrl.dt)
        self.obs_on = isinstance(o, MomentumObserver)
        c = o.c if self.obs_on else np.zeros(nv)
        ed = np.exp(-c * dt)
        self.P = np.vstack([s.a, s.b, r.k1, r.k3, r.k2 * dt, ed, (1.0 - ed) / dt, 0.5 * (1.0 - ed), np.zeros(nv)])
        self.sc = np.array([s.ratio, r.eps, float(s.paper_literal), float(self.obs_on), 0.0, float(self.da._rl)])
        self.S = np.zeros((5, nv))
        # the operators' own buffers: their state stays where step_unchecked would keep it
        self.deca = np.ascontiguousarray(self.da._decay_flat[:: self.da.channels])
        self.decb = np.ascontiguousarray(self.db._decay_flat[:: self.db.channels])
        self.have_prev = False
        self._lim: FloatArray | None = None

    def reset(self) -> None:
        """Zero the state (the operators are reset by the surface)."""
        self.S[:] = 0.0
        self.have_prev = False

    def step(
        self,
        e: FloatArray,
        de: FloatArray,
        a_ref: FloatArray,
        M0: FloatArray,
        C0: FloatArray,
        G0: FloatArray,
        v: FloatArray,
    ) -> FloatArray:
        """One control period; returns the (saturated) torque and fills the controller's signals."""
        da, db, ctrl = self.da, self.db, self.ctrl
        n = da._n
        if n and n % _FLUSH_EVERY == 0:  # subnormals are 10-50x slower and contribute nothing
            for op in (da, db):
                np.copyto(op._z_flat, 0.0, where=np.abs(op._z_flat) < _TINY)
        lim = ctrl.torque_limit
        if lim is not self._lim:  # the limit changes between runs, not between steps
            self._lim = lim
            if lim is not None:
                self.P[8] = lim
            self.sc[4] = 0.0 if lim is None else 1.0
        out = self.kernel(
            e,
            de,
            a_ref,
            M0,
            C0,
            G0,
            v,
            da._buf,
            self.deca,
            da._weights,
            da._x0,
            db._buf,
            self.decb,
            db._weights,
            db._x0,
            self.P,
            self.sc,
            self.S,
            n,
            self.have_prev,
        )
        da._n = db._n = n + 1
        self.have_prev = True
        tau_hat = self.S[1].copy()
        ctrl.signals = {
            "s": out[2],
            "tau_hat": tau_hat,
            "u": out[5],
            "e": e,
            "tau_cmd": out[1],
            "dalpha_e": out[3],
            "bracket": out[4],
        }
        return out[0]


def fused_step_for(ctrl: Any) -> FusedStep | None:
    """A compiled step for ``ctrl`` when its parts are the paper's and numba is installed, else None."""
    from fnftsm.control.observers import MomentumObserver, NullObserver
    from fnftsm.control.reaching import SuperTwisting
    from fnftsm.control.surfaces import FractionalNFTSMSurface
    from fnftsm.fractional.oustaloup import OustaloupOperator

    s, r, o = ctrl.surface, ctrl.reaching, ctrl.observer
    if ctrl.dt is None or not isinstance(s, FractionalNFTSMSurface):
        return None
    if not (isinstance(s.d_alpha, OustaloupOperator) and isinstance(s.d_1ma, OustaloupOperator)):
        return None
    if s.d_alpha.semantics != s.d_1ma.semantics:
        return None
    if not (isinstance(r, SuperTwisting) and r.smooth) or not isinstance(o, MomentumObserver | NullObserver):
        return None
    return FusedStep(ctrl, kernel)

"""Plant integration over one control period with the torque held (sampled-data simulation).

The plant is ``M(q) a + C(q, v) v + g(q) + F(v) = tau + tau_d`` with the joint friction F of
:mod:`fnftsm.dynamics.friction` (rotor armature is part of M). Two schemes (``docs/simulation.md``,
"Plant integration", has the why and the measurements):

- ``"rk4"``: the classic fourth-order Runge–Kutta step of the whole right-hand side, friction
  included (ABA at four stages, the disturbance at the stage times).
- ``"rk4_implicit_friction"``: the same RK4 stages, but each stage acceleration solves the friction
  implicitly over the step, ``M(q_i) a_i = tau + tau_d - (C v_i + g)(q_i) - F(v_i + h a_i)``
  (MuJoCo's implicit damping, per stage, with Coulomb friction included): a decaying mode of rate r
  becomes ``r / (1 + h r)``, stable however stiff the friction. The equation is the minimum of the
  strictly convex ``1/2 (w - v)^T M (w - v) / h - f^T w + sum_i Phi_i(w_i)`` (``w = v + h a``,
  ``Phi_i' = F_i``), found by Newton's method with a line search.

``"auto"`` picks ``"rk4"`` while ``h`` times the largest eigenvalue of ``M^-1 dF/dv`` is at most
:data:`EXPLICIT_LIMIT` (a margin of 5 on RK4's limit 2.79), the implicit scheme otherwise. The stage
arithmetic runs in small compiled helpers writing into preallocated rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from fnftsm._compiled import compile_kernels
from fnftsm.dynamics.friction import joint_friction
from fnftsm.errors import ParameterError

FloatArray = NDArray[np.float64]
compile_kernels()  # joint_friction, called from the stage helpers below

SCHEMES = ("auto", "rk4", "rk4_implicit_friction")
#: "auto" integrates friction explicitly while h * (largest rate of M^-1 dF/dv) is at most this.
EXPLICIT_LIMIT = 0.5
_LOG2 = math.log(2.0)


# ---------------------------------------------------------------- compiled helpers (module level: cached)
# One work array W (20, max(nq, nv, 6)), so that each helper call passes few arguments (a numba call
# costs mostly its arguments): rows q, q2, q3, q4 (first nq columns), then velocity-sized rows (first nv
# columns), then the configuration row [friction in the stages (0/1), coulomb velocity, euclidean, hs, nv, nq].
_Q, _Q2, _Q3, _Q4 = range(4)
_V, _TAU, _D1, _DM, _D4, _U, _V2, _V3, _V4, _A1, _A2, _A3, _TAN, _DAMP, _COUL, _CFG = range(4, 20)


@numba.njit(cache=True)
def _torque(W: Any, vrow: int, drow: int) -> None:  # pragma: no cover
    # u = (tau + d) - F(v), the joint friction F of fnftsm.dynamics.friction (row _CFG[0] = 0: none in the stages)
    with_friction = W[_CFG, 0] != 0.0
    vc = W[_CFG, 1]
    for i in range(int(W[_CFG, 4])):
        x = W[_TAU, i] + W[drow, i]
        if with_friction:
            x = x - joint_friction(W[_DAMP, i], W[_COUL, i], vc, W[vrow, i])[0]
        W[_U, i] = x


@numba.njit(cache=True)
def _begin(W: Any, q: Any, v: Any, tau: Any, D: Any, DM: Any, g: int) -> None:  # pragma: no cover
    # load the step's q, v, tau and (g >= 0) the disturbance at the stage times from the grid; u of stage 1
    for i in range(q.shape[0]):
        W[_Q, i] = q[i]
    for i in range(v.shape[0]):
        W[_V, i] = v[i]
        W[_TAU, i] = tau[i]
        if g >= 0:
            W[_D1, i] = D[g, i]
            W[_DM, i] = DM[g, i]
            W[_D4, i] = D[g + 1, i]
    _torque(W, _V, _D1)


@numba.njit(cache=True)
def _stage(W: Any, a: Any, stage: int, torque: bool) -> None:  # pragma: no cover
    # keep a (stage 1-3), then the next stage's state: q_s+1 = q + c kq, v_s+1 = v + c a with
    # (c, kq) = (hs/2, v), (hs/2, v2), (hs, v3); non-euclidean plants get the tangent c kq in row _TAN
    hs = W[_CFG, 3]
    half = 0.5 * hs
    nv = int(W[_CFG, 4])
    arow = _A1 + stage - 1
    if stage == 1:
        c, kq, vs = half, _V, _V2
    elif stage == 2:
        c, kq, vs = half, _V2, _V3
    else:
        c, kq, vs = hs, _V3, _V4
    for i in range(nv):
        W[arow, i] = a[i]
        W[vs, i] = W[_V, i] + c * a[i]
    if W[_CFG, 2] != 0.0:  # euclidean
        for i in range(nv):
            W[stage, i] = W[_Q, i] + c * W[kq, i]
    else:
        for i in range(nv):
            W[_TAN, i] = c * W[kq, i]
    if torque:
        _torque(W, vs, _D4 if stage == 3 else _DM)


@numba.njit(cache=True)
def _stage_torque(W: Any, stage: int) -> None:  # pragma: no cover
    # u of the next stage once its disturbance row was filled (state-dependent disturbances)
    _torque(W, (_V2, _V3, _V4)[stage - 1], _D4 if stage == 3 else _DM)


@numba.njit(cache=True)
def _final(W: Any, a4: Any, qn: Any, vn: Any) -> None:  # pragma: no cover
    # q_n+1 = q + h/6 (v + 2 (v2 + v3) + v4) (euclidean; else qn gets the tangent),
    # v_n+1 = v + h/6 (a1 + 2 (a2 + a3) + a4)
    sixth = W[_CFG, 3] / 6.0
    euclid = W[_CFG, 2] != 0.0
    for i in range(int(W[_CFG, 4])):
        dq = sixth * (W[_V, i] + 2.0 * (W[_V2, i] + W[_V3, i]) + W[_V4, i])
        if euclid:
            qn[i] = W[_Q, i] + dq
        else:
            qn[i] = dq
        vn[i] = W[_V, i] + sixth * (W[_A1, i] + 2.0 * (W[_A2, i] + W[_A3, i]) + a4[i])


@numba.njit(cache=True)
def _friction_potential(w: Any, v: Any, A: Any, f: Any, fr: Any, vc: float) -> float:  # pragma: no cover
    # 1/2 (w - v)^T A (w - v) - f^T w + sum_i Phi_i(w_i), Phi_i' = damping_i w + coulomb_i tanh(w / vc)
    n = w.shape[0]
    acc = 0.0
    for i in range(n):
        di = w[i] - v[i]
        row = 0.0
        for j in range(n):
            row += A[i, j] * (w[j] - v[j])
        acc += 0.5 * di * row - f[i] * w[i] + 0.5 * fr[0, i] * w[i] * w[i]
        if fr[1, i] != 0.0:
            x = abs(w[i] / vc)
            acc += fr[1, i] * vc * (x + math.log1p(math.exp(-2.0 * x)) - _LOG2)
    return acc


@numba.njit(cache=True)
def _spd_solve(H: Any, g: Any) -> Any:  # pragma: no cover
    """Solve H x = g for a small symmetric positive-definite H by Cholesky (H is overwritten)."""
    n = g.shape[0]
    for j in range(n):
        d = H[j, j]
        for k in range(j):
            d -= H[j, k] * H[j, k]
        d = math.sqrt(d)
        H[j, j] = d
        for i in range(j + 1, n):
            x = H[i, j]
            for k in range(j):
                x -= H[i, k] * H[j, k]
            H[i, j] = x / d
    x = g.copy()
    for i in range(n):  # L y = g
        for k in range(i):
            x[i] -= H[i, k] * x[k]
        x[i] /= H[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        for k in range(i + 1, n):
            x[i] -= H[k, i] * x[k]
        x[i] /= H[i, i]
    return x


@numba.njit(cache=True)
def _implicit_friction(M: Any, v: Any, f: Any, c: float, fr: Any, vc: float, out: Any) -> int:  # pragma: no cover
    """Solve ``M (w - v) / c + F(w) = f`` for w (into out); returns the Newton iterations.

    The solution minimises a strictly convex potential (M symmetric positive definite, F monotone),
    so Newton's method with a backtracking line search converges from any start. Only the upper
    triangle of M is read (older Pinocchio bindings fill only that).
    """
    n = v.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            A[i, j] = M[i, j] / c
            A[j, i] = A[i, j]
    w = v.copy()
    g = np.empty(n)
    H = np.empty((n, n))
    it = 0
    while it < 100:
        it += 1
        for i in range(n):
            fw, slope = joint_friction(fr[0, i], fr[1, i], vc, w[i])
            gi = fw - f[i]
            for j in range(n):
                gi += A[i, j] * (w[j] - v[j])
                H[i, j] = A[i, j]
            g[i] = gi
            H[i, i] += slope
        dw = _spd_solve(H, g)
        for i in range(n):
            dw[i] = -dw[i]
        size = np.max(np.abs(dw))
        scale = 1.0 + np.max(np.abs(w))
        if size <= 1e-14 * scale:
            w += dw
            break
        # backtracking (Armijo) on the potential: Newton with a line search converges from any start
        phi0 = _friction_potential(w, v, A, f, fr, vc)
        slope = g @ dw
        s = 1.0
        wn = w + dw
        while _friction_potential(wn, v, A, f, fr, vc) > phi0 + 1e-4 * s * slope and s > 1e-10:
            s *= 0.5
            wn = w + s * dw
        w = wn
        if s * size <= 1e-13 * scale:
            break
    out[:] = w
    return it


@numba.njit(cache=True)
def _implicit_acceleration(
    M: Any, b: Any, v: Any, u: Any, gh: float, fr: Any, vc: float, a: Any
) -> int:  # pragma: no cover
    """Stage acceleration with the friction implicit over gh: ``M a = u - b - F(v + gh a)``; returns iterations."""
    n = v.shape[0]
    f = np.empty(n)
    for i in range(n):
        f[i] = u[i] - b[i]
    w = np.empty(n)
    it = _implicit_friction(M, v, f, gh, fr, vc, w)
    for i in range(n):
        a[i] = (w[i] - v[i]) / gh
    return it


@numba.njit(cache=True)
def log_row(row: Any, q: Any, v: Any, tau: Any, sig: Any, v2max: float, q2max: float) -> bool:  # pragma: no cover
    """Pack ``[q, v, tau, signals]`` into one log row; True while the sample is admissible.

    Admissible: q, v, tau finite, ``|v|^2 <= v2max`` and ``|q|^2 <= q2max`` (NaN fails every comparison).
    """
    nq, nv = q.shape[0], v.shape[0]
    qq = 0.0
    vv = 0.0
    tt = 0.0
    for i in range(nq):
        row[i] = q[i]
        qq += q[i] * q[i]
    for i in range(nv):
        row[nq + i] = v[i]
        vv += v[i] * v[i]
        row[nq + nv + i] = tau[i]
        tt += tau[i] * tau[i]
    base = nq + 2 * nv
    m = 0
    for r in range(sig.shape[0]):
        for i in range(sig.shape[1]):
            row[base + m] = sig[r, i]
            m += 1
    return vv <= v2max and qq <= q2max and tt < np.inf


class PlantIntegrator:
    """One control period of the plant with the torque held: ``substeps`` steps of the chosen scheme.

    Args:
        plant: the true robot.
        h: control period [s].
        substeps: plant steps per control period.
        scheme: ``"auto"``, ``"rk4"`` or ``"rk4_implicit_friction"`` (module docstring).
        q0: configuration at which ``"auto"`` estimates the friction stiffness.
        disturbance: ``tau_d(t, q, v)`` for state-dependent disturbances, or None when the
            disturbance is given on the stage grid (``grid``).
        grid: ``(D, D_mid)``, the disturbance at the times ``t0 + j hs`` and at their midpoints
            (time-only disturbances, evaluated before the run).
    """

    def __init__(
        self,
        plant: Any,
        h: float,
        substeps: int,
        scheme: str = "auto",
        *,
        q0: FloatArray | None = None,
        disturbance: Callable[[float, FloatArray, FloatArray], Any] | None = None,
        grid: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        if scheme not in SCHEMES:
            raise ParameterError(
                f"integrator = {scheme!r} is unknown; valid: {', '.join(map(repr, SCHEMES))} (see docs/simulation.md)"
            )
        self.plant = plant
        self.hs = h / substeps
        self.substeps = substeps
        self.rate = float(plant.friction_stiffness(plant.neutral() if q0 is None else q0))
        if scheme == "auto":
            scheme = "rk4" if self.hs * self.rate <= EXPLICIT_LIMIT else "rk4_implicit_friction"
        self.scheme = scheme
        damping, coulomb, vc = plant.friction_parameters()
        self.fr = np.vstack([damping, coulomb])
        self.vc = float(vc)
        self.implicit = scheme == "rk4_implicit_friction" and plant.has_friction
        self.euclid = bool(plant.is_euclidean)
        # the implicit scheme solves friction inside each stage's acceleration, not in the stage torque
        nq, nv = plant.nq, plant.nv
        self.W = np.zeros((20, max(nq, nv, 6)))
        self.W[_CFG, :6] = [
            float(plant.has_friction and not self.implicit),
            self.vc,
            float(self.euclid),
            self.hs,
            nv,
            nq,
        ]
        self.W[_DAMP, :nv], self.W[_COUL, :nv] = damping, coulomb
        self.integ = plant.integrate_unchecked
        self.dist = disturbance
        self.grid = grid
        self._no_grid = np.zeros((1, nv))
        self.newton_iterations = 0
        # one ABA per stage, each with its own pin.Data, reading the work rows in place
        import pinocchio as pin

        model = plant.model
        datas = [model.createData() for _ in range(4)]
        W = self.W
        u = W[_U, :nv]
        acc = self._implicit_acceleration if self.implicit else pin.aba
        self._stage_args = [
            (acc, model, datas[0], W[_Q, :nq], W[_V, :nv], u),
            (acc, model, datas[1], W[_Q2, :nq], W[_V2, :nv], u),
            (acc, model, datas[2], W[_Q3, :nq], W[_V3, :nv], u),
            (acc, model, datas[3], W[_Q4, :nq], W[_V4, :nv], u),
        ]
        self._a = np.zeros(nv)
        self._crba, self._nle = pin.crba, pin.nonLinearEffects
        self._rk4 = self._build_rk4()
        if substeps == 1:  # one RK4 step per period: the period's step is the RK4 step itself
            self.step = self._rk4  # type: ignore[method-assign,assignment]

    def metadata(self) -> dict[str, Any]:
        """What the run's metadata records about the plant step."""
        return {
            "integrator": self.scheme,
            "friction_rate_1_s": self.rate,
            "friction_step_factor": self.hs * self.rate,
        }

    def _implicit_acceleration(self, model: Any, data: Any, q: FloatArray, v: FloatArray, u: FloatArray) -> FloatArray:
        # M(q) a = u - (C v + g) - F(v + hs a): friction implicit over the step (the stage's ABA replacement)
        M = self._crba(model, data, q)
        b = self._nle(model, data, q, v)
        self.newton_iterations += _implicit_acceleration(M, b, v, u, self.hs, self.fr, self.vc, self._a)
        return self._a

    def step(self, q: FloatArray, v: FloatArray, tau: FloatArray, t: float, k: int) -> tuple[FloatArray, FloatArray]:
        """Advance ``(q, v)`` over control period ``k`` (starting at time t [s]) with ``tau`` held; new arrays."""
        rk4 = self._rk4
        for j in range(self.substeps):
            q, v = rk4(q, v, tau, t + j * self.hs, k * self.substeps + j)
        return q, v

    def _build_rk4(self) -> Callable[[FloatArray, FloatArray, FloatArray, float, int], tuple[FloatArray, FloatArray]]:
        """The one RK4 step as a closure (its many constants as closure cells: the hot path's cheapest form)."""
        W, grid, dist = self.W, self.grid, self.dist
        nv = self.plant.nv
        (acc, model, d1, _, _, u), (_, _, d2, q2r, v2r, _), (_, _, d3, q3r, v3r, _), (_, _, d4, q4r, v4r, _) = (
            self._stage_args
        )
        euclid, integ, empty = self.euclid, self.integ, np.empty
        tan = W[_TAN, :nv]
        D, DM = (grid[0], grid[1]) if grid is not None else (self._no_grid, self._no_grid)
        half, hs = 0.5 * self.hs, self.hs
        dist_rows = (_DM, _DM, _D4)
        stage_times = (half, half, hs)
        stage_rows = ((q2r, v2r, d2), (q3r, v3r, d3), (q4r, v4r, d4))

        def rk4(q: FloatArray, v: FloatArray, tau: FloatArray, ts: float, g: int) -> tuple[FloatArray, FloatArray]:
            # ABA (or the implicit-friction acceleration) at (q, v), (q2, v2), (q3, v3), (q4, v4), i.e. at ts,
            # ts + hs/2, ts + hs/2, ts + hs, with the disturbance at those times; arithmetic in compiled helpers.
            if grid is not None:
                _begin(W, q, v, tau, D, DM, g)
            else:  # state-dependent disturbance: evaluated in Python at each stage state
                W[_D1, :nv] = dist(ts, q, v)  # type: ignore[misc]
                _begin(W, q, v, tau, D, DM, -1)
            a = acc(model, d1, q, v, u)
            for stage in (1, 2, 3):
                qs, vs, data = stage_rows[stage - 1]
                _stage(W, a, stage, grid is not None)
                if not euclid:
                    qs[:] = integ(q, tan)
                if grid is None:
                    W[dist_rows[stage - 1], :nv] = dist(ts + stage_times[stage - 1], qs, vs)  # type: ignore[misc]
                    _stage_torque(W, stage)
                a = acc(model, data, qs, vs, u)
            qn = empty(q.shape) if euclid else empty(v.shape)
            vn = empty(v.shape)
            _final(W, a, qn, vn)
            if not euclid:
                qn = integ(q, qn)
            return qn, vn

        return rk4

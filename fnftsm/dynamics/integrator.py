"""Plant integration over one control period with the torque held (sampled-data simulation).

The plant is ``M(q) a + C(q, v) v + g(q) + F(v) = tau + tau_d`` with the joint friction
``F(v) = damping * v + coulomb * tanh(v / coulomb_velocity)`` of :class:`~fnftsm.dynamics.RobotModel`
(rotor armature is part of M). Two schemes (see ``docs/simulation.md``, "Plant integration"):

- ``"rk4"``: the classic fourth-order Runge–Kutta step of the whole right-hand side, friction
  included (ABA at four stages, the disturbance at the stage times).
- ``"rk4_implicit_friction"``: the same RK4 stages, but each stage acceleration solves the friction
  implicitly over the step, ``M(q_i) a_i = tau + tau_d - (C v_i + g)(q_i) - F(v_i + h a_i)``
  (MuJoCo's implicit damping, per stage, with Coulomb friction included). For a decaying mode of
  rate r this replaces r by ``r / (1 + h r)``, so ``h r_eff < 1`` and RK4 is stable however stiff
  the friction; the balance ``F(v) = applied torque`` of a joint held by friction is exact. The
  equation is the minimum of the strictly convex ``1/2 (w - v)^T M (w - v) / h - f^T w + sum_i
  Phi_i(w_i)`` (``w = v + h a``, ``Phi_i' = F_i``), found by Newton's method with a line search.
  The friction term is then first-order accurate (the rigid-body terms keep RK4's order). A
  Strang splitting (implicit friction half steps around a friction-free RK4 step) was tried and
  rejected: with friction stiff against the applied torque its fixed point is wrong (a Z1 finger
  slid at twice the speed the friction balance gives).

Explicit RK4 is stable on a decaying mode only while ``h * rate < 2.79``. URDFs often declare joint
damping and Coulomb friction that are stiff against small link inertias: ``h`` times the largest
eigenvalue of ``M^-1 dF/dv`` at 1 ms is 346 for the Unitree Z1 and 745 for the xArm7 (the smoothed
Coulomb term ``coulomb / coulomb_velocity`` dominates). ``"auto"`` picks ``"rk4"`` when that
product is at most :data:`EXPLICIT_LIMIT` (a margin of 5 on RK4's limit, for M(q) changing along
the run) and the implicit scheme otherwise, so friction-free and mildly damped plants run exactly
as before.

The stage arithmetic runs in small compiled helpers (numba, cached on disk) writing into
preallocated rows: in numpy it costs ~10 us per step for ~0.1 us of work.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from fnftsm.errors import ParameterError

FloatArray = NDArray[np.float64]

SCHEMES = ("auto", "rk4", "rk4_implicit_friction")
#: "auto" integrates friction explicitly while h * (largest rate of M^-1 dF/dv) is at most this.
EXPLICIT_LIMIT = 0.5
_LOG2 = math.log(2.0)


# ---------------------------------------------------------------- compiled helpers (module level: cached)
# Work rows. WQ (4, nq): q, q2, q3, q4. WV (15, nv): see below. cfg: [friction kind, coulomb velocity,
# euclidean, hs]. Friction kind 0: none in the stages, 1: viscous, 2: viscous + Coulomb.
_V, _TAU, _D1, _DM, _D4, _U, _V2, _V3, _V4, _A1, _A2, _A3, _TAN, _DAMP, _COUL = range(15)


@numba.njit(cache=True)
def _torque(WV: Any, vrow: int, drow: int, cfg: Any) -> None:  # pragma: no cover
    # u = (tau + d) - F(v), in the order numpy evaluates tau + d - (damping * v + coulomb * tanh(v / vc))
    fk = cfg[0]
    vc = cfg[1]
    for i in range(WV.shape[1]):
        x = WV[_TAU, i] + WV[drow, i]
        vi = WV[vrow, i]
        if fk == 1.0:
            x = x - WV[_DAMP, i] * vi
        elif fk == 2.0:
            x = x - (WV[_DAMP, i] * vi + WV[_COUL, i] * np.tanh(vi / vc))
        WV[_U, i] = x


@numba.njit(cache=True)
def _begin(WQ: Any, WV: Any, q: Any, v: Any, tau: Any, D: Any, DM: Any, g: int, cfg: Any) -> None:  # pragma: no cover
    # load the step's q, v, tau and (g >= 0) the disturbance at the stage times from the grid; u of stage 1
    for i in range(q.shape[0]):
        WQ[0, i] = q[i]
    for i in range(v.shape[0]):
        WV[_V, i] = v[i]
        WV[_TAU, i] = tau[i]
        if g >= 0:
            WV[_D1, i] = D[g, i]
            WV[_DM, i] = DM[g, i]
            WV[_D4, i] = D[g + 1, i]
    _torque(WV, _V, _D1, cfg)


@numba.njit(cache=True)
def _stage(WQ: Any, WV: Any, a: Any, stage: int, cfg: Any, torque: bool) -> None:  # pragma: no cover
    # keep a (stage 1-3), then the next stage's state: q_s+1 = q + c kq, v_s+1 = v + c a with
    # (c, kq) = (hs/2, v), (hs/2, v2), (hs, v3); non-euclidean plants get the tangent c kq in row _TAN
    hs = cfg[3]
    half = 0.5 * hs
    arow = _A1 + stage - 1
    if stage == 1:
        c, kq, vs = half, _V, _V2
    elif stage == 2:
        c, kq, vs = half, _V2, _V3
    else:
        c, kq, vs = hs, _V3, _V4
    euclid = cfg[2] != 0.0
    for i in range(WV.shape[1]):
        WV[arow, i] = a[i]
        WV[vs, i] = WV[_V, i] + c * a[i]
    if euclid:
        for i in range(WQ.shape[1]):
            WQ[stage, i] = WQ[0, i] + c * WV[kq, i]
    else:
        for i in range(WV.shape[1]):
            WV[_TAN, i] = c * WV[kq, i]
    if torque:
        _torque(WV, vs, _D4 if stage == 3 else _DM, cfg)


@numba.njit(cache=True)
def _stage_torque(WV: Any, stage: int, cfg: Any) -> None:  # pragma: no cover
    # u of the next stage once its disturbance row was filled (state-dependent disturbances)
    _torque(WV, (_V2, _V3, _V4)[stage - 1], _D4 if stage == 3 else _DM, cfg)


@numba.njit(cache=True)
def _final(WQ: Any, WV: Any, a4: Any, cfg: Any, qn: Any, vn: Any) -> None:  # pragma: no cover
    # q_n+1 = q + h/6 (v + 2 (v2 + v3) + v4) (euclidean; else qn gets the tangent),
    # v_n+1 = v + h/6 (a1 + 2 (a2 + a3) + a4)
    sixth = cfg[3] / 6.0
    euclid = cfg[2] != 0.0
    for i in range(WV.shape[1]):
        dq = sixth * (WV[_V, i] + 2.0 * (WV[_V2, i] + WV[_V3, i]) + WV[_V4, i])
        if euclid:
            qn[i] = WQ[0, i] + dq
        else:
            qn[i] = dq
        vn[i] = WV[_V, i] + sixth * (WV[_A1, i] + 2.0 * (WV[_A2, i] + WV[_A3, i]) + a4[i])


@numba.njit(cache=True)
def _friction_potential(w: Any, v: Any, A: Any, f: Any, fr: Any, fk: int, vc: float) -> float:  # pragma: no cover
    # 1/2 (w - v)^T A (w - v) - f^T w + sum_i Phi_i(w_i), Phi_i' = damping_i w + coulomb_i tanh(w / vc)
    n = w.shape[0]
    acc = 0.0
    for i in range(n):
        di = w[i] - v[i]
        row = 0.0
        for j in range(n):
            row += A[i, j] * (w[j] - v[j])
        acc += 0.5 * di * row - f[i] * w[i] + 0.5 * fr[0, i] * w[i] * w[i]
        if fk == 2:
            x = abs(w[i] / vc)
            acc += fr[1, i] * vc * (x + math.log1p(math.exp(-2.0 * x)) - _LOG2)
    return acc


@numba.njit(cache=True)
def _implicit_friction(
    M: Any, v: Any, f: Any, c: float, fr: Any, fk: int, vc: float, out: Any
) -> int:  # pragma: no cover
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
            th = np.tanh(w[i] / vc) if fk == 2 else 0.0
            gi = fr[0, i] * w[i] + fr[1, i] * th - f[i]
            for j in range(n):
                gi += A[i, j] * (w[j] - v[j])
                H[i, j] = A[i, j]
            g[i] = gi
            H[i, i] += fr[0, i] + (fr[1, i] / vc * (1.0 - th * th) if fk == 2 else 0.0)
        dw = -np.linalg.solve(H, g)
        size = np.max(np.abs(dw))
        scale = 1.0 + np.max(np.abs(w))
        if size <= 1e-14 * scale:
            w += dw
            break
        # backtracking (Armijo) on the potential: Newton with a line search converges from any start
        phi0 = _friction_potential(w, v, A, f, fr, fk, vc)
        slope = g @ dw
        s = 1.0
        wn = w + dw
        while _friction_potential(wn, v, A, f, fr, fk, vc) > phi0 + 1e-4 * s * slope and s > 1e-10:
            s *= 0.5
            wn = w + s * dw
        w = wn
        if s * size <= 1e-13 * scale:
            break
    out[:] = w
    return it


@numba.njit(cache=True)
def _implicit_acceleration(
    M: Any, b: Any, v: Any, u: Any, gh: float, fr: Any, fk: int, vc: float, a: Any
) -> int:  # pragma: no cover
    """Stage acceleration with the friction implicit over gh: ``M a = u - b - F(v + gh a)``; returns iterations."""
    n = v.shape[0]
    f = np.empty(n)
    for i in range(n):
        f[i] = u[i] - b[i]
    w = np.empty(n)
    it = _implicit_friction(M, v, f, gh, fr, fk, vc, w)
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
        fk = 0 if not plant.has_friction else (2 if np.any(coulomb != 0) else 1)
        self.implicit = scheme == "rk4_implicit_friction" and fk > 0
        self.fk = fk
        self.euclid = bool(plant.is_euclidean)
        # the implicit scheme solves friction inside each stage's acceleration, not in the stage torque
        self.cfg = np.array([0.0 if self.implicit else float(fk), self.vc, float(self.euclid), self.hs])
        self.integ = plant.integrate_unchecked
        nq, nv = plant.nq, plant.nv
        self.WQ = np.zeros((4, nq))
        self.WV = np.zeros((15, nv))
        self.WV[_DAMP], self.WV[_COUL] = damping, coulomb
        self.dist = disturbance
        self.grid = grid
        self._no_grid = np.zeros((1, nv))
        self.newton_iterations = 0
        # one ABA per stage, each with its own pin.Data, reading the work rows in place
        import pinocchio as pin

        model = plant.model
        datas = [model.createData() for _ in range(4)]
        WQ, WV = self.WQ, self.WV
        u = WV[_U]
        acc = self._implicit_acceleration if self.implicit else pin.aba
        self._stage_args = [
            (acc, model, datas[0], WQ[0], WV[_V], u),
            (acc, model, datas[1], WQ[1], WV[_V2], u),
            (acc, model, datas[2], WQ[2], WV[_V3], u),
            (acc, model, datas[3], WQ[3], WV[_V4], u),
        ]
        self._a = np.zeros(nv)
        self._crba, self._nle = pin.crba, pin.nonLinearEffects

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
        self.newton_iterations += _implicit_acceleration(M, b, v, u, self.hs, self.fr, self.fk, self.vc, self._a)
        return self._a

    def step(self, q: FloatArray, v: FloatArray, tau: FloatArray, t: float, k: int) -> tuple[FloatArray, FloatArray]:
        """Advance ``(q, v)`` over control period ``k`` (starting at time t [s]) with ``tau`` held; new arrays."""
        for j in range(self.substeps):
            q, v = self._rk4(q, v, tau, t + j * self.hs, k * self.substeps + j)
        return q, v

    def _rk4(self, q: FloatArray, v: FloatArray, tau: FloatArray, ts: float, g: int) -> tuple[FloatArray, FloatArray]:
        # The one RK4 step: ABA at (q, v), (q2, v2), (q3, v3), (q4, v4) at ts, ts + hs/2, ts + hs/2, ts + hs,
        # with the disturbance at those times; stage arithmetic in the compiled helpers above.
        WQ, WV, cfg, grid = self.WQ, self.WV, self.cfg, self.grid
        (aba, model, d1, _, _, u), (_, _, d2, q2r, v2r, _), (_, _, d3, q3r, v3r, _), (_, _, d4, q4r, v4r, _) = (
            self._stage_args
        )
        euclid = self.euclid
        if grid is not None:
            _begin(WQ, WV, q, v, tau, grid[0], grid[1], g, cfg)
            a = aba(model, d1, q, v, u)
            _stage(WQ, WV, a, 1, cfg, True)
            if not euclid:
                q2r[:] = self.integ(q, WV[_TAN])
            a = aba(model, d2, q2r, v2r, u)
            _stage(WQ, WV, a, 2, cfg, True)
            if not euclid:
                q3r[:] = self.integ(q, WV[_TAN])
            a = aba(model, d3, q3r, v3r, u)
            _stage(WQ, WV, a, 3, cfg, True)
            if not euclid:
                q4r[:] = self.integ(q, WV[_TAN])
            a = aba(model, d4, q4r, v4r, u)
        else:  # state-dependent disturbance: evaluated in Python at each stage state
            dist, half, hs = self.dist, 0.5 * self.hs, self.hs
            WV[_D1] = dist(ts, q, v)  # type: ignore[misc]
            _begin(WQ, WV, q, v, tau, self._no_grid, self._no_grid, -1, cfg)
            a = aba(model, d1, q, v, u)
            for stage, (qr_, vr_, dd, drow, tt) in enumerate(
                ((q2r, v2r, d2, _DM, ts + half), (q3r, v3r, d3, _DM, ts + half), (q4r, v4r, d4, _D4, ts + hs)), 1
            ):
                _stage(WQ, WV, a, stage, cfg, False)
                if not euclid:
                    qr_[:] = self.integ(q, WV[_TAN])
                WV[drow] = dist(tt, qr_, vr_)  # type: ignore[misc]
                _stage_torque(WV, stage, cfg)
                a = aba(model, dd, qr_, vr_, u)
        qn = np.empty_like(q) if euclid else np.empty_like(v)
        vn = np.empty_like(v)
        _final(WQ, WV, a, cfg, qn, vn)
        if not euclid:
            qn = self.integ(q, qn)
        return qn, vn

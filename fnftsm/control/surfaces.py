"""Sliding surfaces and the control terms they imply.

Each surface maps the tracking error ``e = q_ref ⊖ q`` (paper eq. 9) and its rate ``de = v_ref - v``
to the sliding variable ``s`` and, given the reaching-law output ``R`` (the desired ``-ds/dt``),
returns the acceleration correction ``u`` of the control law ``tau = M0 (a_ref + u) + C0 v + G0 - tau_hat``.
(The NFTSM surface follows the paper's eq. (32), which yields ``ds/dt = -lambda gamma |de|^(gamma-1) R``.)

Sampled-data use: ``reset()``, then per control period ``value(e, de)`` followed by
``control(e, de, R)`` (fractional surfaces step their operators there). Continuous-time use:
``n_states``, ``cont_init``, ``cont_value``, ``cont_control`` and ``cont_derivative`` expose the
operator states for a simulator that integrates them together with the plant; they accept leading
batch axes (e of shape (k, nv), x of shape (k, n_states * nv)) to evaluate many states at once.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fnftsm._compiled import CompiledPart, compiled_part, kernel, rows
from fnftsm._validation import flag, per_joint
from fnftsm.errors import ParameterError
from fnftsm.fractional.oustaloup import oustaloup_step

FloatArray = NDArray[np.float64]


class SlidingSurface(ABC):
    """Abstract sliding surface for ``nv`` joints."""

    #: number of continuous-time states per joint
    n_states: int = 0
    #: internal signals (each shape (nv,)) of the last step that :meth:`extra_signals` returns
    signal_names: tuple[str, ...] = ()
    #: the methods a surface's compiled functions replace (:func:`~fnftsm._compiled.compiled_part`)
    compiled_methods: tuple[str, ...] = ("value", "control", "reset", "advance")

    def __init__(self, nv: int) -> None:
        self.nv = int(nv)

    def reset(self, e0: FloatArray, de0: FloatArray) -> None:  # noqa: B027 - stateless surfaces need nothing
        """Prepare for a run starting at error ``e0`` and rate ``de0``."""

    @abstractmethod
    def value(self, e: FloatArray, de: FloatArray) -> FloatArray:
        """Sliding variable s at this control step."""

    @abstractmethod
    def control(self, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """Acceleration correction u given the reaching-law output R at this control step."""

    def advance(self, e: FloatArray, de: FloatArray, dt: float) -> None:  # noqa: B027 - stateless surfaces
        """Advance the internal state over one control period, after the torque was applied."""

    def velocity_gain(self, reaching: Any, dt: float | None) -> float:
        """Linear gain from the velocity error to u at the sliding manifold [1/s] (0: none)."""
        return 0.0

    @abstractmethod
    def params(self) -> dict[str, Any]:
        """JSON-friendly parameters (for metadata)."""

    def extra_signals(self) -> dict[str, FloatArray]:
        """Internal signals of the last step worth logging (none by default)."""
        return {}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """The compiled form of this surface for a control period dt [s], or None (composed path only)."""
        return None

    # continuous-time form (stateless surfaces: trivial)
    def cont_init(self, e0: FloatArray, de0: FloatArray) -> FloatArray:
        """Initial continuous-time state, shape (n_states * nv,)."""
        return np.zeros(self.n_states * self.nv)

    def cont_value(self, x: FloatArray, e: FloatArray, de: FloatArray) -> FloatArray:
        """Sliding variable from the continuous-time state."""
        return self.value(e, de)

    def cont_control(self, x: FloatArray, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """Acceleration correction from the continuous-time state."""
        return self.control(e, de, reach)

    def cont_derivative(self, x: FloatArray, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """Time derivative of the continuous-time state (same shape as x)."""
        return np.zeros_like(x)

    def cont_parts(self) -> list[tuple[str, Any]]:
        """The objects the continuous-time form calls besides the surface (``(what, object)`` pairs)."""
        return []


def _odd_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not float(value).is_integer() or int(value) <= 0 or int(value) % 2 == 0:
        raise ParameterError(
            f"{name} = {value!r} must be a positive odd integer (paper eq. 12: p and q are positive odd numbers); "
            "the paper uses p = 3, q = 5"
        )
    return int(value)


class LinearSurface(SlidingSurface):
    """Linear surface ``s = de + Lambda e`` (classic sliding mode baselines).

    With ``ds/dt = -R`` the acceleration correction is ``u = R + Lambda de``.

    Args:
        nv: number of joints.
        lam: slope Lambda [1/s], scalar or per joint, > 0.
    """

    batch_capable = True

    def __init__(self, nv: int, lam: ArrayLike = 10.0) -> None:
        super().__init__(nv)
        self.lam = per_joint("lam", lam, nv, positive=True, rule="a Hurwitz sliding surface needs Lambda > 0")

    def value(self, e: FloatArray, de: FloatArray) -> FloatArray:
        """S = de + Lambda e."""
        return de + self.lam * e

    def control(self, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """U = R + Lambda de."""
        return reach + self.lam * de

    def velocity_gain(self, reaching: Any, dt: float | None) -> float:
        """Lambda + dR/ds (0 when the reaching law has no finite slope)."""
        slope = reaching.slope()
        return float(np.max(self.lam + slope)) if np.all(np.isfinite(slope)) else 0.0

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"surface": "linear", "lam": self.lam.tolist()}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows lam for :func:`linear_surface_value` and :func:`linear_surface_control`."""
        return compiled_part(self, LinearSurface, rows(self.nv, self.lam))


@kernel
def linear_surface_value(P: Any, e: Any, de: Any, s: Any) -> None:  # pragma: no cover
    """:meth:`LinearSurface.value` compiled (P: its rows)."""
    for j in range(e.shape[0]):
        s[j] = de[j] + P[0, j] * e[j]


@kernel
def linear_surface_control(P: Any, de: Any, R: Any, u: Any) -> None:  # pragma: no cover
    """:meth:`LinearSurface.control` compiled."""
    for j in range(de.shape[0]):
        u[j] = R[j] + P[0, j] * de[j]


class NFTSMSurface(SlidingSurface):
    """Non-singular fast terminal sliding surface, paper eq. (11): ``s = e + lambda |de|^gamma sign(de)``.

    The acceleration correction is method 2's (eq. 32):
    ``u = 1 / (lambda gamma) |de|^(2 - gamma) sign(de) + R``.

    Args:
        nv: number of joints.
        lam: lambda [s^gamma], scalar or per joint, > 0 (paper: 0.8).
        gamma: exponent, 1 < gamma < 2 (paper: 1.5).
    """

    batch_capable = True

    def __init__(self, nv: int, lam: ArrayLike = 0.8, gamma: float = 1.5) -> None:
        super().__init__(nv)
        self.lam = per_joint("lam", lam, nv, positive=True, rule="paper eq. (11)")
        g = float(gamma)
        if not 1.0 < g < 2.0:
            raise ParameterError(
                f"gamma = {gamma!r} must satisfy 1 < gamma < 2 (paper eq. 11: non-singular terminal surface); "
                "the paper uses gamma = 1.5"
            )
        self.gamma = g

    def value(self, e: FloatArray, de: FloatArray) -> FloatArray:
        """S = e + lambda |de|^gamma sign(de)."""
        return e + self.lam * np.abs(de) ** self.gamma * np.sign(de)

    def control(self, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """U = |de|^(2-gamma) sign(de) / (lambda gamma) + R (eq. 32)."""
        return np.abs(de) ** (2.0 - self.gamma) * np.sign(de) / (self.lam * self.gamma) + reach

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"surface": "nftsm", "lam": self.lam.tolist(), "gamma": self.gamma}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows lam, gamma for :func:`nftsm_surface_value` and :func:`nftsm_surface_control`."""
        return compiled_part(self, NFTSMSurface, rows(self.nv, self.lam, self.gamma))


@kernel
def nftsm_surface_value(P: Any, e: Any, de: Any, s: Any) -> None:  # pragma: no cover
    """:meth:`NFTSMSurface.value` compiled (P: rows lam, gamma)."""
    for j in range(e.shape[0]):
        s[j] = e[j] + P[0, j] * abs(de[j]) ** P[1, j] * np.sign(de[j])


@kernel
def nftsm_surface_control(P: Any, de: Any, R: Any, u: Any) -> None:  # pragma: no cover
    """:meth:`NFTSMSurface.control` compiled."""
    for j in range(de.shape[0]):
        u[j] = abs(de[j]) ** (2.0 - P[1, j]) * np.sign(de[j]) / (P[0, j] * P[1, j]) + R[j]


class FractionalNFTSMSurface(SlidingSurface):
    """Fractional non-singular fast terminal sliding surface, paper eq. (12).

    ``s = D^alpha e + a e + b |e|^(q/p) sign(e)``, and from eqs. (13), (16) and (28) the
    acceleration correction ``u = D^(1-alpha) [ R + a de + b (q/p) |e|^(q/p - 1) de ]``.

    The paper's eqs. (13), (17), (28), (31), (33) write the last term with an extra factor
    ``sign(e)``; the derivative of ``b |e|^(q/p) sign(e)`` has none, so the correct form is the
    default and ``paper_literal=True`` selects the paper's text.

    Args:
        nv: number of joints.
        d_alpha: operator for D^alpha (an object from :func:`fnftsm.fractional.derivative` with
            ``channels = nv``), order alpha.
        d_one_minus_alpha: operator for D^(1-alpha), order 1 - alpha.
        a: gain a [1/s^alpha], scalar or per joint, > 0 (paper: 60).
        b: gain b, scalar or per joint, > 0 (paper: 5).
        p: positive odd integer (paper: 3).
        q: positive odd integer with 1 < q/p < 2 (paper: 5).
        paper_literal: use the paper's ``... de sign(e)`` term instead of the correct derivative.
        cont_alpha: continuous-time filter for D^alpha (an ``OustaloupFilter``), for the
            continuous-time form; None if the surface is only used sampled.
        cont_one_minus_alpha: continuous-time filter for D^(1-alpha).
        caputo: in the continuous-time form, feed the filters ``x - x(0)`` (Caputo semantics)
            instead of ``x`` (Riemann–Liouville, what filters started at rest compute).
    """

    batch_capable = True

    def __init__(
        self,
        nv: int,
        d_alpha: Any,
        d_one_minus_alpha: Any,
        *,
        a: ArrayLike = 60.0,
        b: ArrayLike = 5.0,
        p: int = 3,
        q: int = 5,
        paper_literal: bool = False,
        cont_alpha: Any = None,
        cont_one_minus_alpha: Any = None,
        caputo: bool = False,
    ) -> None:
        super().__init__(nv)
        self.a = per_joint("a", a, nv, positive=True, rule="paper eq. (12): a is a positive number")
        self.b = per_joint("b", b, nv, positive=True, rule="paper eq. (12): b is a positive number")
        self.p = _odd_positive_int("p", p)
        self.q = _odd_positive_int("q", q)
        ratio = self.q / self.p
        if not 1.0 < ratio < 2.0:
            raise ParameterError(
                f"q/p = {ratio:.6g} must satisfy 1 < q/p < 2 (got p={self.p}, q={self.q}; paper eq. 12, "
                "non-singularity); the paper uses p = 3, q = 5"
            )
        self.ratio = ratio
        self.alpha = float(d_alpha.order)
        if not 0.0 < self.alpha < 1.0:
            raise ParameterError(f"alpha = {self.alpha!r} must satisfy 0 < alpha < 1 (paper eq. 12)")
        if abs(float(d_one_minus_alpha.order) - (1.0 - self.alpha)) > 1e-12:
            raise ParameterError(
                f"the second operator has order {d_one_minus_alpha.order!r}; it must be 1 - alpha = "
                f"{1 - self.alpha!r} (paper eq. 28)"
            )
        for name, op in (("d_alpha", d_alpha), ("d_one_minus_alpha", d_one_minus_alpha)):
            if int(op.channels) != nv:
                raise ParameterError(f"{name} has {op.channels} channels; it needs one per joint ({nv})")
        self.d_alpha = d_alpha
        self.d_1ma = d_one_minus_alpha
        self.paper_literal = flag("paper_literal", paper_literal)
        self.cont_alpha = cont_alpha
        self.cont_1ma = cont_one_minus_alpha
        self.caputo = flag("caputo", caputo)
        self._na = 0 if cont_alpha is None else int(cont_alpha.n_states)
        self._nb = 0 if cont_one_minus_alpha is None else int(cont_one_minus_alpha.n_states)
        self.n_states = self._na + self._nb
        self._dalpha_e = np.zeros(nv)
        self._bracket = np.zeros(nv)
        self._e0 = np.zeros(nv)
        self._b0 = np.zeros(nv)
        self._pw_e: FloatArray | None = None
        self._pw = np.zeros(nv)

    # -- the pieces (hot path: |e|^(q/p - 1) is computed once per step and shared)
    def _power(self, e: FloatArray) -> FloatArray:
        # b |e|^(q/p - 1); then b |e|^(q/p) sign(e) = (b |e|^(q/p - 1)) e
        self._pw_e = e
        self._pw = self.b * np.abs(e) ** (self.ratio - 1.0)
        return self._pw

    def _terminal(self, e: FloatArray) -> FloatArray:
        return self._power(e) * e

    def _bracket_of(self, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        pw = self._pw if self._pw_e is e else self._power(e)
        # R + a de + b q/p |e|^(q/p-1) de = R + (a + q/p b |e|^(q/p-1)) de
        if self.paper_literal:
            return reach + (self.a + self.ratio * pw * np.sign(e)) * de
        return reach + (self.a + self.ratio * pw) * de

    @property
    def last_bracket(self) -> FloatArray:
        """The bracket under D^(1-alpha) at the last step."""
        return self._bracket

    signal_names = ("dalpha_e", "bracket")

    def extra_signals(self) -> dict[str, FloatArray]:
        """D^alpha e and the bracket under D^(1-alpha) of the last step."""
        return {"dalpha_e": self._dalpha_e, "bracket": self._bracket}

    def velocity_gain(self, reaching: Any, dt: float | None) -> float:
        """``max(a) g`` sampled (g weighs the newest sample of D^(1-alpha)); 0 in continuous time."""
        return float(np.max(self.a) * self.d_1ma.gain) if dt is not None else 0.0

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows a, b, q/p, paper_literal, one scratch state row; ``arrays`` = both operators' compiled forms.

        For :func:`fractional_surface_value` and :func:`fractional_surface_control`. None when a
        subclass changes how s, u or the bracket are computed; an operator without a compiled form
        appears as None in ``arrays`` (the controller then runs the composed parts).
        """
        forms = tuple(getattr(op, "compiled_form", lambda: None)() for op in (self.d_alpha, self.d_1ma))
        params = rows(self.nv, self.a, self.b, self.ratio, float(self.paper_literal))
        extra = ("_power", "_bracket_of", "_terminal")
        return compiled_part(self, FractionalNFTSMSurface, params, state_rows=1, arrays=forms, extra=extra)

    # -- sampled data
    def reset(self, e0: FloatArray, de0: FloatArray) -> None:
        """Reset both operators."""
        self.d_alpha.reset()
        self.d_1ma.reset()

    def value(self, e: FloatArray, de: FloatArray) -> FloatArray:
        """S = D^alpha e + a e + b |e|^(q/p) sign(e); steps the D^alpha operator."""
        self._dalpha_e = self.d_alpha.step_unchecked(e)
        # D^alpha e + a e + b |e|^(q/p) sign(e) = D^alpha e + (a + b |e|^(q/p-1)) e
        return self._dalpha_e + (self.a + self._power(e)) * e

    def control(self, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """U = D^(1-alpha)[bracket]; steps the D^(1-alpha) operator."""
        self._bracket = self._bracket_of(e, de, reach)
        return np.asarray(self.d_1ma.step_unchecked(self._bracket), dtype=float)

    # -- continuous time: state = [D^alpha filter states (nv * na), D^(1-alpha) filter states (nv * nb)]
    def _require_cont(self) -> None:
        if self.cont_alpha is None or self.cont_1ma is None:
            raise ParameterError(
                "this fractional surface has no continuous-time filters; build it with cont_alpha= and "
                "cont_one_minus_alpha= (fnftsm.fractional.OustaloupFilter), e.g. through fnftsm.method1(..., dt=None)"
            )

    def cont_init(self, e0: FloatArray, de0: FloatArray) -> FloatArray:
        """Filters start at rest."""
        self._require_cont()
        self._e0 = e0.copy()
        return np.zeros(self.n_states * self.nv)

    def _split(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        # x: (..., n_states * nv) with optional leading batch axes (see fnftsm.control._continuous)
        lead = x.shape[:-1]
        xa = x[..., : self.nv * self._na].reshape(*lead, self.nv, self._na)
        xb = x[..., self.nv * self._na :].reshape(*lead, self.nv, self._nb)
        return xa, xb

    def cont_parts(self) -> list[tuple[str, Any]]:
        """The two continuous-time filters."""
        return [("D^alpha filter", self.cont_alpha), ("D^(1-alpha) filter", self.cont_1ma)]

    def _alpha_input(self, e: FloatArray) -> FloatArray:
        return e - self._e0 if self.caputo else e

    def cont_value(self, x: FloatArray, e: FloatArray, de: FloatArray) -> FloatArray:
        """S from the D^alpha filter output."""
        xa, _ = self._split(x)
        self._dalpha_e = self.cont_alpha.output(xa, self._alpha_input(e))
        return self._dalpha_e + self.a * e + self._terminal(e)

    def cont_control(self, x: FloatArray, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """U from the D^(1-alpha) filter output."""
        _, xb = self._split(x)
        self._bracket = self._bracket_of(e, de, reach)
        return np.asarray(self.cont_1ma.output(xb, self._bracket_input(self._bracket)), dtype=float)

    def cont_set_bracket0(self, bracket0: FloatArray) -> None:
        """Record the bracket at t0 (Caputo semantics feeds bracket - bracket(t0))."""
        self._b0 = bracket0.copy()

    def _bracket_input(self, bracket: FloatArray) -> FloatArray:
        return bracket - self._b0 if self.caputo else bracket

    def cont_derivative(self, x: FloatArray, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """Filter state derivatives (call after cont_value and cont_control at the same state)."""
        xa, xb = self._split(x)
        da = self.cont_alpha.derivative(xa, self._alpha_input(e))
        db = self.cont_1ma.derivative(xb, self._bracket_input(self._bracket))
        lead = x.shape[:-1]
        return np.concatenate([da.reshape(*lead, -1), db.reshape(*lead, -1)], axis=-1)

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {
            "surface": "fractional_nftsm",
            "a": self.a.tolist(),
            "b": self.b.tolist(),
            "p": self.p,
            "q": self.q,
            "alpha": self.alpha,
            "paper_literal": self.paper_literal,
        }


@kernel
def fractional_surface_value(P: Any, S: Any, e: Any, s: Any, dalpha_e: Any, op_alpha: Any) -> None:  # pragma: no cover
    """:meth:`FractionalNFTSMSurface.value` compiled: steps D^alpha (``op_alpha``) into dalpha_e.

    P: rows a, b, q/p, paper_literal; S row 0 keeps ``b |e|^(q/p - 1)`` for the control.
    """
    oustaloup_step(op_alpha, e, dalpha_e)
    for j in range(e.shape[0]):
        pw = P[1, j] * abs(e[j]) ** (P[2, j] - 1.0)
        S[0, j] = pw
        s[j] = dalpha_e[j] + (P[0, j] + pw) * e[j]


@kernel
def fractional_surface_control(
    P: Any, S: Any, e: Any, de: Any, R: Any, u: Any, bracket: Any, op_1ma: Any
) -> None:  # pragma: no cover
    """:meth:`FractionalNFTSMSurface.control` compiled: the bracket, then D^(1-alpha) (``op_1ma``) of it into u."""
    for j in range(e.shape[0]):
        if P[3, j] != 0.0:
            bracket[j] = R[j] + (P[0, j] + P[2, j] * S[0, j] * np.sign(e[j])) * de[j]
        else:
            bracket[j] = R[j] + (P[0, j] + P[2, j] * S[0, j]) * de[j]
    oustaloup_step(op_1ma, bracket, u)


class PDSurface(SlidingSurface):
    """Computed torque's PD / PID term as a surface: ``s = Kp e + Kd de + Ki ∫e dt``, ``u = s + R``.

    With no reaching law (``R = 0``) the control law becomes computed torque,
    ``tau = M0 (a_ref + Kp e + Kd de + Ki ∫e) + C0 v + G0 - tau_hat``, whose exact-model error
    dynamics are ``e'' = -s``. Its state is the error integral (sampled: rectangle rule).

    Args:
        nv: number of joints.
        kp: proportional gain [1/s^2], > 0.
        kd: derivative gain [1/s], > 0.
        ki: integral gain [1/s^3], >= 0 (PID when > 0).
    """

    batch_capable = True

    n_states = 1

    def __init__(self, nv: int, kp: ArrayLike = 400.0, kd: ArrayLike = 40.0, ki: ArrayLike = 0.0) -> None:
        super().__init__(nv)
        self.kp = per_joint("kp", kp, nv, positive=True)
        self.kd = per_joint("kd", kd, nv, positive=True)
        self.ki = per_joint("ki", ki, nv, nonnegative=True)
        self._integral = np.zeros(nv)

    def reset(self, e0: FloatArray, de0: FloatArray) -> None:
        """Zero the error integral."""
        self._integral = np.zeros(self.nv)

    def value(self, e: FloatArray, de: FloatArray) -> FloatArray:
        """S = Kp e + Kd de + Ki ∫e."""
        return self.kp * e + self.kd * de + self.ki * self._integral

    def control(self, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """U = s + R."""
        return self.value(e, de) + reach

    def advance(self, e: FloatArray, de: FloatArray, dt: float) -> None:
        """Accumulate the error integral over one period."""
        self._integral = self._integral + dt * e

    def velocity_gain(self, reaching: Any, dt: float | None) -> float:
        """Kd: the sampled loop needs dt * Kd < 2."""
        return float(np.max(self.kd))

    def cont_value(self, x: FloatArray, e: FloatArray, de: FloatArray) -> FloatArray:
        """S with the integral taken from the state x."""
        return self.kp * e + self.kd * de + self.ki * x

    def cont_control(self, x: FloatArray, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """U = s + R."""
        return self.cont_value(x, e, de) + reach

    def cont_derivative(self, x: FloatArray, e: FloatArray, de: FloatArray, reach: FloatArray) -> FloatArray:
        """d/dt ∫e = e."""
        return np.array(np.broadcast_to(e, x.shape))

    def params(self) -> dict[str, Any]:
        """Parameters."""
        return {"surface": "pd", "kp": self.kp.tolist(), "kd": self.kd.tolist(), "ki": self.ki.tolist()}

    def compiled_form(self, dt: float) -> CompiledPart | None:
        """Rows kp, kd, ki and one state row (the integral) for the ``pd_surface_*`` kernels."""
        return compiled_part(self, PDSurface, rows(self.nv, self.kp, self.kd, self.ki), state_rows=1)


@kernel
def pd_surface_value(P: Any, S: Any, e: Any, de: Any, s: Any) -> None:  # pragma: no cover
    """:meth:`PDSurface.value` compiled (P: rows kp, kd, ki; S row 0: the integral)."""
    for j in range(e.shape[0]):
        s[j] = P[0, j] * e[j] + P[1, j] * de[j] + P[2, j] * S[0, j]


@kernel
def pd_surface_control(P: Any, S: Any, e: Any, de: Any, R: Any, u: Any) -> None:  # pragma: no cover
    """:meth:`PDSurface.control` compiled."""
    for j in range(e.shape[0]):
        u[j] = (P[0, j] * e[j] + P[1, j] * de[j] + P[2, j] * S[0, j]) + R[j]


@kernel
def pd_surface_advance(S: Any, e: Any, dt: float) -> None:  # pragma: no cover
    """:meth:`PDSurface.advance` compiled."""
    for j in range(e.shape[0]):
        S[0, j] = S[0, j] + dt * e[j]

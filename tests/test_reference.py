"""Tests of fnftsm.reference: analytic derivatives, waypoints, continuity, validation."""

from __future__ import annotations

import numpy as np
import pytest

from fnftsm.errors import NonFiniteError, ParameterError, ShapeError
from fnftsm.reference import (
    ConstantReference,
    PaperReference,
    QuinticReference,
    Reference,
    SinusoidReference,
)

# Central differences with step h have truncation error ~ h² f'''/6 and round-off ~ eps |f| / h.
# With h = 1e-5 and derivatives up to ~1e3 (quintic a' over short segments), the truncation term
# is ~2e-8 and the round-off ~1e-10, so 1e-6 absolute plus 1e-6 relative is a safe bound.
FD_STEP = 1e-5
FD_RTOL = 1e-6
FD_ATOL = 1e-6
# Values that should agree to round-off (same formula, or scalar vs vectorized path).
EXACT_ATOL = 1e-12


def _references() -> dict[str, Reference]:
    rng = np.random.default_rng(42)
    waypoints = rng.uniform(-1.5, 1.5, size=(4, 3))
    return {
        "paper": PaperReference(),
        "sinusoid": SinusoidReference(
            home=[0.1, -0.4, 0.7],
            amplitude=[0.5, 0.2, -0.3],
            frequency=[0.5, 1.3, 0.0],
            phase=[0.0, 1.0, 2.0],
        ),
        "quintic": QuinticReference(waypoints, [0.0, 0.7, 1.1, 2.5]),
        "constant": ConstantReference([0.3, -0.2]),
    }


# Sample times: before, inside every quintic segment (away from the waypoints, where the
# jerk jumps and a finite difference straddling them would be only O(h) accurate) and after.
TIMES = np.array([-0.5, 0.13, 0.42, 0.9, 1.6, 2.2, 3.0, 7.31])


@pytest.mark.parametrize("name", ["paper", "sinusoid", "quintic", "constant"])
def test_derivatives_match_central_differences(name: str) -> None:
    """v_ref and a_ref equal central differences of q_ref and v_ref, on both evaluation paths."""
    ref = _references()[name]

    def scalar_path(ts: np.ndarray) -> tuple[np.ndarray, ...]:
        rows = [ref.evaluate(float(tk)) for tk in ts]
        return tuple(np.array([row[i] for row in rows]) for i in range(3))

    for evaluate in (ref.evaluate_many, scalar_path):
        q_p, v_p, _ = evaluate(TIMES + FD_STEP)
        q_m, v_m, _ = evaluate(TIMES - FD_STEP)
        _, v, a = evaluate(TIMES)
        np.testing.assert_allclose(v, (q_p - q_m) / (2 * FD_STEP), rtol=FD_RTOL, atol=FD_ATOL)
        np.testing.assert_allclose(a, (v_p - v_m) / (2 * FD_STEP), rtol=FD_RTOL, atol=FD_ATOL)


@pytest.mark.parametrize("name", ["paper", "sinusoid", "quintic", "constant"])
def test_scalar_and_vectorized_paths_agree(name: str) -> None:
    """evaluate(t) row by row equals evaluate_many(t), with shapes (nv,) and (N, nv) in float64."""
    ref = _references()[name]
    q_all, v_all, a_all = ref.evaluate_many(TIMES)
    assert q_all.shape == v_all.shape == a_all.shape == (TIMES.size, ref.nv)
    for k, tk in enumerate(TIMES):
        q, v, a = ref.evaluate(float(tk))
        assert q.shape == v.shape == a.shape == (ref.nv,)
        assert q.dtype == np.float64
        np.testing.assert_allclose(q, q_all[k], atol=EXACT_ATOL, rtol=0)
        np.testing.assert_allclose(v, v_all[k], atol=EXACT_ATOL, rtol=0)
        np.testing.assert_allclose(a, a_all[k], atol=EXACT_ATOL, rtol=0)


def test_paper_reference_closed_form() -> None:
    """PaperReference is q = (cos πt, sin πt) with v and a from the chain rule."""
    t = np.linspace(0.0, 10.0, 101)
    q, v, a = PaperReference().evaluate_many(t)
    w = np.pi
    np.testing.assert_allclose(q, np.column_stack([np.cos(w * t), np.sin(w * t)]), atol=EXACT_ATOL)
    np.testing.assert_allclose(v, w * np.column_stack([-np.sin(w * t), np.cos(w * t)]), atol=EXACT_ATOL)
    np.testing.assert_allclose(a, -(w**2) * q, atol=EXACT_ATOL)


def test_sinusoid_broadcasts_scalars() -> None:
    """Scalar amplitude, frequency and phase apply to every joint; q(0) = home + A sin φ."""
    ref = SinusoidReference(home=[1.0, 2.0, 3.0], amplitude=0.5, frequency=2.0, phase=0.25)
    assert ref.nv == 3
    q, v, _ = ref.evaluate(0.0)
    np.testing.assert_allclose(q, np.array([1.0, 2.0, 3.0]) + 0.5 * np.sin(0.25), atol=EXACT_ATOL)
    np.testing.assert_allclose(v, np.full(3, 0.5 * 2 * np.pi * 2.0 * np.cos(0.25)), atol=EXACT_ATOL)


def test_quintic_passes_through_waypoints_at_rest() -> None:
    """At each waypoint time the quintic equals the waypoint with zero velocity and acceleration."""
    waypoints = np.array([[0.0, 1.0], [0.5, -1.0], [2.0, 0.0], [1.0, 1.0]])
    times = np.array([0.5, 1.0, 3.0, 3.2])
    ref = QuinticReference(waypoints, times)
    for tk, wk in zip(times, waypoints, strict=True):
        q, v, a = ref.evaluate(float(tk))
        np.testing.assert_allclose(q, wk, atol=EXACT_ATOL)
        np.testing.assert_allclose(v, 0.0, atol=EXACT_ATOL)
        np.testing.assert_allclose(a, 0.0, atol=EXACT_ATOL)
    q, v, a = ref.evaluate_many(times)
    np.testing.assert_allclose(q, waypoints, atol=EXACT_ATOL)
    np.testing.assert_allclose(v, 0.0, atol=EXACT_ATOL)
    np.testing.assert_allclose(a, 0.0, atol=EXACT_ATOL)


def test_quintic_holds_outside_the_time_range() -> None:
    """Before the first time the first waypoint is held, after the last the last one, at rest."""
    ref = QuinticReference([[0.0, 1.0], [2.0, 3.0]], [1.0, 2.0])
    q, v, a = ref.evaluate_many([-3.0, 0.0, 5.0, 100.0])
    np.testing.assert_allclose(q, [[0.0, 1.0], [0.0, 1.0], [2.0, 3.0], [2.0, 3.0]], atol=EXACT_ATOL)
    np.testing.assert_allclose(v, 0.0, atol=EXACT_ATOL)
    np.testing.assert_allclose(a, 0.0, atol=EXACT_ATOL)
    q0, v0, _ = ref.evaluate(-3.0)
    np.testing.assert_allclose(q0, [0.0, 1.0], atol=EXACT_ATOL)
    np.testing.assert_allclose(v0, 0.0, atol=EXACT_ATOL)


def test_quintic_is_c2_at_segment_boundaries() -> None:
    """q, v and a are continuous across waypoints: one-sided values differ by O(δ)."""
    rng = np.random.default_rng(42)
    waypoints = rng.uniform(-1.0, 1.0, size=(5, 2))
    times = np.array([0.0, 0.4, 1.0, 1.3, 2.0])
    ref = QuinticReference(waypoints, times)
    delta = 1e-7
    q_l, v_l, a_l = ref.evaluate_many(times - delta)
    q_r, v_r, a_r = ref.evaluate_many(times + delta)
    # Over 2δ the changes are bounded by 2δ max|v|, 2δ max|a|, 2δ max|jerk|; with segment
    # lengths >= 0.3 s and |Δq| <= 2, max|jerk| = 60 |Δq| / T³ <= 4.5e3, so 1e-3 is loose.
    boundary_tol = 1e-3
    np.testing.assert_allclose(q_l, q_r, atol=boundary_tol)
    np.testing.assert_allclose(v_l, v_r, atol=boundary_tol)
    np.testing.assert_allclose(a_l, a_r, atol=boundary_tol)


def test_quintic_midpoint_and_single_waypoint() -> None:
    """A segment is halfway at its mid time with peak speed 15/8 Δ/T; one waypoint is constant."""
    ref = QuinticReference([[0.0], [2.0]], [0.0, 4.0])
    q, v, a = ref.evaluate(2.0)
    np.testing.assert_allclose(q, [1.0], atol=EXACT_ATOL)
    np.testing.assert_allclose(v, [15.0 / 8.0 * 2.0 / 4.0], atol=EXACT_ATOL)
    np.testing.assert_allclose(a, [0.0], atol=EXACT_ATOL)
    single = QuinticReference([[0.3, 0.4]], [1.0])
    for t in (0.0, 1.0, 2.0):
        q1, v1, _ = single.evaluate(t)
        np.testing.assert_allclose(q1, [0.3, 0.4], atol=EXACT_ATOL)
        np.testing.assert_allclose(v1, 0.0, atol=EXACT_ATOL)
    q_many, _, _ = single.evaluate_many([0.0, 2.0])
    np.testing.assert_allclose(q_many, [[0.3, 0.4], [0.3, 0.4]], atol=EXACT_ATOL)


def test_evaluate_returns_fresh_arrays() -> None:
    """Mutating a returned array does not change later evaluations (no shared buffers)."""
    for ref in _references().values():
        q, v, a = ref.evaluate(5.0)
        q += 1.0
        v += 1.0
        a += 1.0
        q2, v2, a2 = ref.evaluate(5.0)
        np.testing.assert_allclose(q2, q - 1.0, atol=EXACT_ATOL)
        np.testing.assert_allclose(v2, v - 1.0, atol=EXACT_ATOL)
        np.testing.assert_allclose(a2, a - 1.0, atol=EXACT_ATOL)


def test_to_dict_is_json_and_repr_names_class() -> None:
    """to_dict() is JSON-serializable and carries the class name."""
    import json

    for ref in _references().values():
        d = json.loads(json.dumps(ref.to_dict()))
        assert d["type"] == type(ref).__name__
        assert type(ref).__name__ in repr(ref)


def test_constructor_errors() -> None:
    """Bad shapes, non-finite values, negative frequencies and unsorted times raise named errors."""
    with pytest.raises(ShapeError, match="home"):
        SinusoidReference(home=[[0.0, 1.0]], amplitude=1.0, frequency=1.0)
    with pytest.raises(ShapeError, match="amplitude"):
        SinusoidReference(home=[0.0, 1.0], amplitude=[1.0, 2.0, 3.0], frequency=1.0)
    with pytest.raises(ParameterError, match="frequency"):
        SinusoidReference(home=[0.0], amplitude=1.0, frequency=-1.0)
    with pytest.raises(NonFiniteError, match="phase"):
        SinusoidReference(home=[0.0], amplitude=1.0, frequency=1.0, phase=np.nan)
    with pytest.raises(ShapeError, match="waypoints"):
        QuinticReference([0.0, 1.0], [0.0, 1.0])
    with pytest.raises(ShapeError, match="times"):
        QuinticReference([[0.0], [1.0]], [0.0, 1.0, 2.0])
    with pytest.raises(ParameterError, match="strictly increasing"):
        QuinticReference([[0.0], [1.0], [2.0]], [0.0, 1.0, 1.0])
    with pytest.raises(NonFiniteError, match="waypoints"):
        QuinticReference([[0.0], [np.inf]], [0.0, 1.0])
    with pytest.raises(NonFiniteError, match="times"):
        QuinticReference([[0.0], [1.0]], [0.0, np.nan])
    with pytest.raises(ShapeError, match="q"):
        ConstantReference(1.0)
    with pytest.raises(NonFiniteError, match="q"):
        ConstantReference([0.0, np.nan])
    with pytest.raises(ShapeError, match="t"):
        PaperReference().evaluate_many(np.zeros((2, 2)))

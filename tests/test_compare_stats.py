"""Statistics, budgets and fronts of a fair comparison (fnftsm.tuning.statistics, budgets, fronts), on fixed data."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from fnftsm.errors import ParameterError
from fnftsm.tuning.budgets import Budget, auto_levels, parse_budget
from fnftsm.tuning.fronts import hypervolume, pareto_front, reference_point
from fnftsm.tuning.statistics import cell_summary, cell_verdicts, ratio_of_medians_ci, wilcoxon_p

#: Fixed paired data: per-case RMSE of two methods on the same 8 held-out cases.
A = np.array([2.1e-4, 2.4e-4, 1.9e-4, 2.8e-4, 2.2e-4, 2.6e-4, 2.0e-4, 2.3e-4])
B = np.array([1.0e-4, 1.3e-4, 0.9e-4, 1.2e-4, 1.1e-4, 1.4e-4, 1.0e-4, 1.05e-4])


def test_wilcoxon_matches_scipy_and_exact_value():
    """The p-value is scipy's paired signed-rank test on the log values; all 8 differences positive: 2/2^8."""
    assert wilcoxon_p(A, B) == pytest.approx(stats.wilcoxon(np.log(A), np.log(B)).pvalue, rel=1e-12)
    assert wilcoxon_p(A, B) == pytest.approx(2.0 / 2**8, rel=1e-12)  # exact two-sided p, every sign the same
    assert wilcoxon_p(A, A) == 1.0  # no difference at all: nothing to test


def test_bootstrap_interval_matches_scipy_and_a_plain_resampling():
    """The interval is scipy's paired percentile bootstrap; an independent numpy resampling agrees to 3 %."""
    lo, hi = ratio_of_medians_ci(A, B, seed=3)
    ref = stats.bootstrap(
        (A, B),
        lambda x, y, axis: np.median(x, axis=axis) / np.median(y, axis=axis),
        paired=True,
        vectorized=True,
        method="percentile",
        n_resamples=9999,
        rng=np.random.default_rng(3),
    ).confidence_interval
    assert (lo, hi) == pytest.approx((ref.low, ref.high), rel=1e-12)
    rng = np.random.default_rng(11)
    idx = rng.integers(0, A.size, size=(40000, A.size))
    ratios = np.median(A[idx], axis=1) / np.median(B[idx], axis=1)
    # the percentile interval's endpoints are order statistics of a discrete distribution (8 cases):
    # two resamplings of 1e4 and 4e4 agree to a few per cent
    np.testing.assert_allclose((lo, hi), np.percentile(ratios, [2.5, 97.5]), rtol=0.03)
    point = np.median(A) / np.median(B)
    assert lo <= point <= hi and lo > 1.0


def test_verdicts_best_tied_worse():
    """A clearly better method is best; a copy of it with tiny multiplicative noise is tied; the other worse."""
    rng = np.random.default_rng(0)
    twin = B * np.exp(rng.normal(0.0, 0.02, B.size))
    v = cell_verdicts({"slow": A, "fast": B, "twin": twin}, seed=1)
    assert [m for m in v] == sorted(v, key=lambda m: v[m].rank)
    best = next(m for m in v if v[m].rank == 1)
    assert best in {"fast", "twin"}
    other = "twin" if best == "fast" else "fast"
    assert v[best].verdict == "tied" and v[best].tied_with == (other,)
    assert v[other].verdict == "tied" and v[other].ci95_ratio_to_best[0] <= 1.0 <= v[other].ci95_ratio_to_best[1]
    assert v["slow"].verdict == "worse" and v["slow"].ci95_ratio_to_best[0] > 1.0
    assert v["slow"].p_value == pytest.approx(wilcoxon_p(A, B if best == "fast" else twin))
    assert cell_summary(v).startswith("tied: ")
    solo = cell_verdicts({"slow": A, "fast": B})
    assert solo["fast"].verdict == "best" and solo["slow"].verdict == "worse"
    assert cell_summary(solo) == "fast best"


def test_identical_up_to_noise_is_tied_at_the_stated_rate():
    """Two methods whose paired cases differ only by symmetric noise are called tied in >= 90 % of 200 cells."""
    rng = np.random.default_rng(5)
    tied = 0
    for k in range(200):
        base = rng.lognormal(-8.0, 0.3, 16)
        a = base * np.exp(rng.normal(0.0, 0.1, 16))
        b = base * np.exp(rng.normal(0.0, 0.1, 16))
        v = cell_verdicts({"a": a, "b": b}, seed=k)
        tied += all(x.verdict == "tied" for x in v.values())
    assert tied >= 180  # nominal 95 %; the percentile interval on 16 cases is a little narrow


def test_statistics_refuse_bad_input():
    """Unpaired, too short, non-positive or non-finite samples are refused with the rule."""
    with pytest.raises(ParameterError, match="same length"):
        wilcoxon_p(A, B[:5])
    with pytest.raises(ParameterError, match=">= 2"):
        ratio_of_medians_ci([1.0], [1.0])
    with pytest.raises(ParameterError, match="finite positive"):
        ratio_of_medians_ci([1.0, math.nan], [1.0, 2.0])
    with pytest.raises(ParameterError, match="same held-out cases"):
        cell_verdicts({"a": A, "b": B[:4]})


def test_budget_parsing_and_auto_levels():
    """Auto levels are the lowest, geometric middle and highest default levels, rounded up; bad text names the rule."""
    spec = parse_budget("chattering=auto")
    levels = [b.value for b in spec.budgets([5010.98, 588.48, None, 260.2])]
    assert levels == [261.0, 1150.0, 5020.0]  # sqrt(260.2 * 5010.98) = 1141.8 -> 1150 (3 digits, up)
    assert all(b.metric == "chattering" for b in spec.budgets([1.0]))
    assert parse_budget("effort=40,20").values == (20.0, 40.0)
    assert parse_budget("chattering=auto:5").levels == 5
    assert auto_levels([0.0, 0.2], 3, log=False) == [0.0, 0.1, 0.2]
    assert auto_levels([3.0, 3.0]) == [3.0]
    with pytest.raises(ParameterError, match="valid budget metrics: chattering, effort, peak_torque, saturation"):
        parse_budget("rmse=auto")
    with pytest.raises(ParameterError, match="not a number"):
        parse_budget("chattering=1e3,lots")
    with pytest.raises(ParameterError, match="needs levels"):
        parse_budget("chattering")
    with pytest.raises(ParameterError, match="at least one method"):
        auto_levels([None, math.inf])
    b = Budget("chattering", 5000.0)
    assert b.constraint == "chattering<=5000" and b.holds(5400.0) and not b.holds(5600.0)


def test_pareto_front_and_hypervolume():
    """The front drops dominated points; the log-log hypervolume equals the area counted on a fine grid."""
    pts = [(1e-4, 1e4), (2e-4, 2e3), (3e-4, 5e3), (5e-4, 1e3), (1e-4, 2e4)]
    assert pareto_front(pts) == [0, 1, 3]
    ref = reference_point(pts, (True, True))
    assert ref == pytest.approx((5e-4 * 10**0.1, 2e4 * 10**0.1))
    hv = hypervolume(pts, ref, (True, True))
    lx, ly = np.log10([p[0] for p in pts]), np.log10([p[1] for p in pts])
    rx, ry = np.log10(ref)
    gx = np.linspace(lx.min(), rx, 801)[:-1] + (rx - lx.min()) / 1600
    gy = np.linspace(ly.min(), ry, 801)[:-1] + (ry - ly.min()) / 1600
    X, Y = np.meshgrid(gx, gy)
    dominated = np.zeros_like(X, dtype=bool)
    for x, y in zip(lx, ly, strict=True):
        dominated |= (X >= x) & (Y >= y)
    grid = dominated.mean() * (rx - lx.min()) * (ry - ly.min())
    assert hv == pytest.approx(grid, rel=5e-3)
    assert hypervolume([(1.0, 1.0)], (0.5, 2.0), (True, True)) == 0.0  # beyond the reference: nothing
    # adding a dominated point changes nothing; adding a better one adds area
    assert hypervolume([*pts, (4e-4, 6e3)], ref, (True, True)) == pytest.approx(hv)
    assert hypervolume([*pts, (1.5e-4, 1.5e3)], ref, (True, True)) > hv
    # every permutation gives the same area
    assert {round(hypervolume(list(p), ref, (True, True)), 12) for p in itertools.permutations(pts[:4])} == {
        round(hypervolume(pts[:4], ref, (True, True)), 12)
    }

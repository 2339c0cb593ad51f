"""Nominal versus true: perturbations change exactly what they declare."""

from __future__ import annotations

import numpy as np
import pytest

import fnftsm
from fnftsm.dynamics import perturb_from_record, rebuild_robot

EXACT = 1e-12


def test_payload_shows_in_gravity(two_link):
    """A 2 kg payload at the tool frame adds m g l cos terms to g(q) exactly."""
    p = fnftsm.perturb(two_link, payload=fnftsm.Payload("tool", 2.0))
    q = np.array([0.4, -0.9])
    dg = p.gravity(q) - two_link.gravity(q)
    g = 9.8
    expected = [2.0 * g * (np.cos(q[0]) + np.cos(q[0] + q[1])), 2.0 * g * np.cos(q[0] + q[1])]
    np.testing.assert_allclose(dg, expected, atol=EXACT * 100)
    assert two_link.gravity(q)[0] != p.gravity(q)[0]  # nominal untouched


def test_mass_scale_scales_inertia_matrix(two_link):
    """Scaling every mass (density) by k scales M and g by k."""
    p = fnftsm.perturb(two_link, mass_scale=1.3)
    q = np.array([0.1, 0.7])
    np.testing.assert_allclose(p.mass_matrix(q), 1.3 * two_link.mass_matrix(q), rtol=EXACT)
    np.testing.assert_allclose(p.gravity(q), 1.3 * two_link.gravity(q), rtol=EXACT)


def test_per_link_inertia_scale(two_link):
    """Scaling link 2's rotational inertia by 2 adds I2 = 0.23 to the M entries it enters."""
    p = fnftsm.perturb(two_link, inertia_scale={"link2": 2.0})
    q = np.array([0.0, 0.5])
    np.testing.assert_allclose(p.mass_matrix(q) - two_link.mass_matrix(q), 0.23 * np.ones((2, 2)), atol=1e-12)


def test_com_shift(two_link):
    """Moving link 2's c.o.m. 0.1 m outward changes G2 by m2 g 0.1 cos(q1 + q2)."""
    p = fnftsm.perturb(two_link, com_shift={"joint2": [0.1, 0.0, 0.0]})
    q = np.array([0.3, 0.2])
    np.testing.assert_allclose(p.gravity(q)[1] - two_link.gravity(q)[1], 8.75 * 9.8 * 0.1 * np.cos(0.5), rtol=1e-12)


def test_friction_and_armature(two_link):
    """Viscous and Coulomb friction enter forward dynamics; armature enters M."""
    p = fnftsm.perturb(two_link, viscous=[2.0, 1.0], coulomb=[0.5, 0.0], armature=[0.1, 0.2])
    q, v, tau = np.array([0.2, 0.3]), np.array([1.0, -2.0]), np.array([10.0, 5.0])
    np.testing.assert_allclose(np.diag(p.mass_matrix(q) - two_link.mass_matrix(q)), [0.1, 0.2], atol=1e-12)
    f = np.array([2.0 * 1.0 + 0.5 * np.tanh(1.0 / 1e-2), 1.0 * -2.0])
    np.testing.assert_allclose(p.friction(v), f, rtol=1e-12)
    a = p.forward_dynamics(q, v, tau)
    np.testing.assert_allclose(p.mass_matrix(q) @ a + p.nonlinear_effects(q, v) + f, tau, atol=1e-9)
    np.testing.assert_allclose(p.inverse_dynamics(q, v, a), tau, atol=1e-9)


def test_random_perturbation_is_seeded_and_bounded(panda):
    """Seeded random perturbations are reproducible and stay within their bounds."""
    rp = fnftsm.dynamics.RandomPerturbation(mass=0.2, inertia=0.1, com=0.01, seed=7)
    a, b = fnftsm.perturb(panda, random=rp), fnftsm.perturb(panda, random=rp)
    q = panda.neutral()
    np.testing.assert_array_equal(a.mass_matrix(q), b.mass_matrix(q))
    c = fnftsm.perturb(panda, random=fnftsm.dynamics.RandomPerturbation(mass=0.2, seed=8))
    assert np.abs(a.mass_matrix(q) - c.mass_matrix(q)).max() > 0
    for d in a.perturbation[-1]["random_drawn"]:
        assert 0.8 <= d["mass_factor"] <= 1.2
        assert max(abs(x) for x in d["com_shift_m"]) <= 0.01


def test_record_rebuilds_the_same_plant(two_link):
    """A perturbation history re-applied to the nominal gives the same dynamics; so does rebuild_robot."""
    p = fnftsm.perturb(
        two_link,
        payload=fnftsm.Payload("tool", 1.5, (0.0, 0.0, 0.1)),
        viscous=0.3,
        random=fnftsm.dynamics.RandomPerturbation(mass=0.1, seed=1),
    )
    q, v = np.array([0.3, -0.4]), np.array([0.5, 0.1])
    r = perturb_from_record(two_link, p.perturbation)
    np.testing.assert_allclose(r.nonlinear_effects(q, v), p.nonlinear_effects(q, v), rtol=1e-14)
    rb = rebuild_robot(p.spec, geometry=False)
    np.testing.assert_allclose(rb.mass_matrix(q), p.mass_matrix(q), rtol=1e-14)
    np.testing.assert_allclose(rb.friction(v), p.friction(v), rtol=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (lambda: {"mass_scale": -1.0}, "mass_scale = -1.0"),
        (lambda: {"payload": fnftsm.Payload("tool", 0.0)}, r"Payload.mass = 0.0 \[kg\] must be a positive"),
        (lambda: {"payload": fnftsm.Payload("hand", 1.0)}, "frame 'hand' is not in robot"),
        (lambda: {"viscous": [-1.0, 0.0]}, "viscous .* must be >= 0"),
        (lambda: {"mass_scale": {"link9": 1.1}}, "'link9' is neither a joint nor a link"),
        (lambda: {"random": fnftsm.dynamics.RandomPerturbation(mass=1.5)}, "RandomPerturbation.mass = 1.5"),
    ],
)
def test_bad_perturbations(two_link, kwargs, match):
    """Invalid perturbations raise ParameterError naming the value and the rule (payloads: when built)."""
    with pytest.raises(fnftsm.errors.ParameterError, match=match):
        fnftsm.perturb(two_link, **kwargs())

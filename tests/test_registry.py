"""The controller registry: names and aliases, parameter spaces, parameter files."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from fnftsm.control.registry import (
    CONTROLLER_SPECS,
    Param,
    ParameterSpace,
    controller_names,
    get_controller,
    load_params,
    resolve_name,
    split_pq,
)
from fnftsm.errors import ParameterError, StabilityError
from fnftsm.studies import Case
from fnftsm.tuning.study import default_point


@pytest.mark.parametrize("name", list(CONTROLLER_SPECS))
def test_space_is_valid_for_every_factory(name, two_link):
    """Every space point maps to keywords the factory accepts; sampled points build or are refused cleanly.

    20 seeded random points per controller at 1 kHz: each builds a controller or raises the library's
    StabilityError / ParameterError (recorded as infeasible by a study), never anything else; the
    factory's defaults (the paper's gains) are a point of the space.
    """
    spec = CONTROLLER_SPECS[name]
    rng = np.random.default_rng(42)
    accepted = set(spec.parameters())
    built = 0
    for _ in range(20):
        point = {}
        for p in spec.space.params:
            if p.choices is not None:
                point[p.name] = p.choices[rng.integers(len(p.choices))]
            elif p.log:
                point[p.name] = float(np.exp(rng.uniform(np.log(p.low), np.log(p.high))))
            else:
                point[p.name] = float(rng.uniform(p.low, p.high))
        spec.space.check(point)
        kwargs = spec.space.kwargs(point)
        assert set(kwargs) <= accepted, set(kwargs) - accepted
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                spec.build(two_link, 1e-3, **kwargs)
            built += 1
        except (StabilityError, ParameterError):
            pass
    assert built > 0, f"no sampled point of {name} builds"
    assert default_point(spec, spec.space, {}) is not None


def test_pq_choices_are_valid_odd_pairs():
    """The p/q choices of method 1 are pairs of positive odd integers with 1 < q/p < 2 (eq. 12)."""
    choices = get_controller("method1").space["pq"].choices
    assert "3/5" in choices
    for c in choices:
        p, q = split_pq(c).values()
        assert p % 2 == 1 and q % 2 == 1 and 1 < q / p < 2


def test_aliases_and_unknown_names():
    """Aliases resolve to one canonical name everywhere; an unknown name lists the valid ones."""
    for alias, canonical in (
        ("ctc", "ctc_pd"),
        ("computed_torque", "ctc_pd"),
        ("ctc_pd", "ctc_pd"),
        ("boundary_layer_smc", "bl_smc"),
        ("ctc_pid", "ctc_pid"),
    ):
        assert resolve_name(alias) == canonical
        assert Case(controller=alias).controller == canonical
    from fnftsm.cli.simulate import CONTROLLERS

    assert set(controller_names(aliases=True)) == set(CONTROLLERS)
    with pytest.raises(ParameterError, match=r"'method4' is unknown; valid controllers: method1, .*bl_smc"):
        get_controller("method4")


def test_space_narrow_extend_and_check():
    """A space narrows inside its ranges, extends with new parameters, and names values outside it."""
    space = get_controller("ctc_pd").space
    narrow = space.narrowed(kp=(100.0, 900.0), c=50.0)
    assert (narrow["kp"].low, narrow["kp"].high) == (100.0, 900.0) and narrow["c"].choices == (50.0,)
    with pytest.raises(ParameterError, match="must stay inside its range"):
        space.narrowed(kp=(1.0, 10.0))
    wide = space.extended(Param("kp", 1.0, 1e6, log=True), Param("ki", 1.0, 10.0))
    assert wide["kp"].low == 1.0 and "ki" in wide.names
    with pytest.raises(ParameterError, match=r"kd = 1000000000\.0 is outside its space"):
        space.check({"kd": 1e9})
    with pytest.raises(ParameterError, match="'zz' is not in the space"):
        space.check({"zz": 1.0})
    with pytest.raises(ParameterError, match="log range needs low > 0"):
        ParameterSpace((Param("x", 0.0, 1.0, log=True),))


def test_build_refuses_unknown_parameter(two_link):
    """A keyword the factory does not accept is an error naming it and listing the valid ones."""
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) kz for controller 'ctc_pd'; valid parameters"):
        get_controller("ctc").build(two_link, 1e-3, kz=1.0)


def test_load_params_best_json_and_plain(tmp_path):
    """Parameters load from a best.json (its params) or a plain object; another method's best.json is refused."""
    best = tmp_path / "best.json"
    best.write_text(json.dumps({"robot": "two_link", "method": "ctc_pd", "scenario": "paper", "params": {"kp": 900}}))
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps({"kp": 800}))
    assert load_params(best, "ctc") == {"kp": 900}
    assert load_params(plain) == {"kp": 800}
    assert Case(controller="ctc_pd", params=str(best)).params == {"kp": 900}
    with pytest.raises(ParameterError, match="tuned for 'ctc_pd', not 'method1'"):
        load_params(best, "method1")

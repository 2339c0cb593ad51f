"""Tests of fnftsm.result: validation, slicing, exact save/load round trip, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fnftsm.errors import FnftsmError, ParameterError, ShapeError
from fnftsm.result import ARRAY_NAMES, Result, package_versions

N, NQ, NV = 50, 3, 2  # nq > nv, as with a continuous joint (cos, sin) plus a revolute one


def _random_result(rng: np.random.Generator | None = None) -> Result:
    rng = rng or np.random.default_rng(42)
    t = np.arange(N) * 1e-3
    arrays = {name: rng.standard_normal((N, NQ if name in ("q", "q_ref") else NV)) for name in ARRAY_NAMES[1:]}
    return Result(
        t=t,
        **arrays,
        signals={"gain": rng.standard_normal((N, NV)), "flag": rng.random(N) > 0.5, "idx": np.arange(N)},
        metadata={
            "robot": "two_link",
            "nq": NQ,
            "nv": NV,
            "dt": 1e-3,
            "seed": np.int64(42),  # numpy scalar: normalized to int
            "joint_names": ("j1", "j2"),  # tuple: normalized to list
            "status": "complete",
            "divergence": None,
            "gains": {"k": [1.0, 2.5e-17]},
            "nan_value": float("nan"),
        },
    )


def _assert_same(a: Result, b: Result) -> None:
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert getattr(b, name).dtype == np.float64
    assert a.signals.keys() == b.signals.keys()
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)
        assert a.signals[key].dtype == b.signals[key].dtype


def test_round_trip_is_exact(tmp_path: Path) -> None:
    """Save then load restores every array bit for bit, signal dtypes and the metadata."""
    res = _random_result()
    for compress in (True, False):
        path = res.save(tmp_path / f"run_{compress}.npz", compress=compress)
        back = Result.load(path)
        _assert_same(res, back)
        # NaN != NaN, so compare the JSON text (NaN serializes as the token NaN).
        assert json.dumps(back.metadata, sort_keys=True) == json.dumps(res.metadata, sort_keys=True)
        assert back.metadata["seed"] == 42
        assert back.metadata["joint_names"] == ["j1", "j2"]


def test_saved_file_layout(tmp_path: Path) -> None:
    """The archive holds the arrays by name, signals as 'signal:NAME' and metadata as JSON text."""
    res = _random_result()
    path = res.save(tmp_path / "run")  # suffix added
    assert path.name == "run.npz"
    with np.load(path, allow_pickle=False) as data:
        for name in ARRAY_NAMES:
            np.testing.assert_array_equal(data[name], getattr(res, name))
        assert {"signal:gain", "signal:flag", "signal:idx"} <= set(data.files)
        assert json.loads(str(data["metadata"][()]))["robot"] == "two_link"


def test_sizes_and_slicing() -> None:
    """n_samples, len, nq, nv, duration; truncated and slice_time cut every array and signal."""
    res = _random_result()
    assert len(res) == res.n_samples == N
    assert (res.nq, res.nv) == (NQ, NV)
    np.testing.assert_allclose(res.duration, (N - 1) * 1e-3, rtol=1e-12)
    first = res.truncated(10)
    assert len(first) == 10
    np.testing.assert_array_equal(first.q, res.q[:10])
    np.testing.assert_array_equal(first.signals["flag"], res.signals["flag"][:10])
    assert json.dumps(first.metadata) == json.dumps(res.metadata)
    assert "N=10" in repr(first)
    window = res.slice_time(0.010, 0.0195)
    np.testing.assert_array_equal(window.t, res.t[10:20])
    np.testing.assert_array_equal(window.tau, res.tau[10:20])
    np.testing.assert_array_equal(window.signals["gain"], res.signals["gain"][10:20])
    first.q[0, 0] = 123.0  # a copy: the original is untouched
    assert res.q[0, 0] != 123.0


def test_from_arrays_defaults() -> None:
    """from_arrays fills zeros, tau_cmd = tau, q_ref = q, e = q_ref - q when nq == nv."""
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([t, 2 * t])
    q_ref = q + 0.5
    res = Result.from_arrays(t, q, np.zeros_like(q), tau=np.ones_like(q), q_ref=q_ref, metadata={"a": 1})
    np.testing.assert_array_equal(res.tau_cmd, res.tau)
    np.testing.assert_allclose(res.e, 0.5, rtol=0, atol=1e-15)  # (q + 0.5) - q: a few ulp of |q| <= 2
    np.testing.assert_array_equal(res.tau_hat, 0.0)
    assert res.metadata == {"a": 1}
    with pytest.raises(ParameterError, match="pass e"):
        Result.from_arrays(t, np.zeros((11, 3)), np.zeros((11, 2)))


def test_shape_errors_name_the_array() -> None:
    """A mismatched array raises ShapeError whose message names it."""
    res = _random_result()
    fields = {name: getattr(res, name) for name in ARRAY_NAMES}
    for bad in ("tau", "q_ref", "e", "s"):
        broken = dict(fields)
        broken[bad] = fields[bad][:-1]
        with pytest.raises(ShapeError, match=rf"^{bad} must have shape"):
            Result(**broken)
    with pytest.raises(ShapeError, match="t must"):
        Result(**{**fields, "t": np.zeros((N, 1))})
    with pytest.raises(ShapeError, match="signals"):
        Result(**fields, signals={"x": np.zeros(N - 1)})


def test_other_validation_errors() -> None:
    """Non-increasing t, object signals and non-JSON metadata raise ParameterError."""
    fields = {name: getattr(_random_result(), name) for name in ARRAY_NAMES}
    t_bad = fields["t"].copy()
    t_bad[5] = t_bad[4]
    with pytest.raises(ParameterError, match="strictly increasing"):
        Result(**{**fields, "t": t_bad})
    with pytest.raises(ParameterError, match="dtype"):
        Result(**fields, signals={"x": np.array(["a"] * N)})
    with pytest.raises(ParameterError, match="JSON"):
        Result(**fields, metadata={"f": object()})
    res = Result(**fields)
    with pytest.raises(ParameterError, match="n = 0"):
        res.truncated(0)
    with pytest.raises(ParameterError, match="no sample"):
        res.slice_time(5.0, 6.0)
    with pytest.raises(ParameterError, match="t0 <= t1"):
        res.slice_time(0.02, 0.01)


def test_load_rejects_non_results(tmp_path: Path) -> None:
    """Loading a foreign file raises ParameterError (an FnftsmError) naming the path and the gap."""
    other = tmp_path / "other.npz"
    np.savez(other, t=np.zeros(3), q=np.zeros((3, 1)))
    with pytest.raises(ParameterError, match=r"missing v, tau") as info:
        Result.load(other)
    assert isinstance(info.value, FnftsmError)
    assert "other.npz" in str(info.value)
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    with pytest.raises(ParameterError, match="cannot read"):
        Result.load(text)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ParameterError, match="single array"):
        Result.load(single)
    with pytest.raises(FileNotFoundError):
        Result.load(tmp_path / "missing.npz")


def test_package_versions() -> None:
    """package_versions lists numpy's installed version and tolerates missing packages."""
    versions = package_versions()
    assert versions["numpy"] == np.__version__
    assert set(versions) == {"fnftsm", "numpy", "scipy", "pin", "python"}
    json.dumps(versions)

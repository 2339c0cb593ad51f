"""Tests of fnftsm.result: validation, slicing, exact save/load round trip, errors."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fnftsm.errors import FnftsmError, ParameterError, ResultFileError, ShapeError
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
    """Loading a foreign file raises ResultFileError (an FnftsmError and ValueError) naming the path and the gap."""
    other = tmp_path / "other.npz"
    np.savez(other, t=np.zeros(3), q=np.zeros((3, 1)))
    with pytest.raises(ResultFileError, match="format marker") as info:
        Result.load(other)
    assert isinstance(info.value, FnftsmError) and isinstance(info.value, ValueError)
    assert "other.npz" in str(info.value)
    marked = tmp_path / "marked.npz"
    np.savez(marked, t=np.zeros(3), q=np.zeros((3, 1)), fnftsm_result_format=np.array(1))
    with pytest.raises(ResultFileError, match=r"missing v, tau"):
        Result.load(marked)
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    with pytest.raises(ResultFileError, match=r"not an \.npz"):
        Result.load(text)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ResultFileError, match="single array"):
        Result.load(single)
    with pytest.raises(FileNotFoundError):
        Result.load(tmp_path / "missing.npz")
    with pytest.raises(ResultFileError, match="directory"):
        Result.load(tmp_path)


def _rewrite(src: Path, dst: Path, change: dict[str, bytes]) -> Path:
    """Copy the archive ``src`` to ``dst`` with some entries' raw .npy bytes replaced (or added)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, change.get(info.filename[:-4], zin.read(info)))
        for key in set(change) - {i.filename[:-4] for i in zin.infolist()}:
            zout.writestr(key + ".npy", change[key])
    return dst


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, arr, allow_pickle=False)
    return buf.getvalue()


def _object_npy() -> bytes:
    """An npy entry declaring an object array (what np.save writes with pickling), with pickle-like bytes."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|O", "fortran_order": False, "shape": (N,)})
    return buf.getvalue() + b"\x80\x04" + b"." * 64


def test_load_bounds_sizes_depth_and_dtypes(tmp_path: Path) -> None:
    """Every malformed archive raises one ResultFileError naming the file.

    Bomb, deep metadata, string/object arrays, lying header, newer format, truncation, flipped bits:
    never a raw zlib, Recursion, Memory or Value error.
    """
    good = _random_result().save(tmp_path / "good.npz")
    # a decompression bomb: 40 MB of zeros in a ~40 kB entry, refused past max_bytes before decompressing
    bomb = _rewrite(good, tmp_path / "bomb.npz", {"signal:big": _npy(np.zeros((N, 100_000)))})
    with zipfile.ZipFile(tmp_path / "bomb_c.npz", "w", zipfile.ZIP_DEFLATED) as z:
        with zipfile.ZipFile(bomb) as zin:
            for info in zin.infolist():
                z.writestr(info.filename, zin.read(info))
    assert (tmp_path / "bomb_c.npz").stat().st_size < 1_000_000
    with pytest.raises(ResultFileError, match=r"decompresses to .* over the limit"):
        Result.load(tmp_path / "bomb_c.npz", max_bytes=10e6)
    meta = '{"deep": ' + "[" * 5000 + "]" * 5000 + "}"  # text: json.loads would recurse on it
    cases = {
        "deep": ({"metadata": _npy(np.array(meta))}, "nested 5001 levels"),
        "strings": ({"signal:gain": _npy(np.array(["a"] * N))}, "dtype <U1"),
        "objects": ({"signal:gain": _object_npy()}, "dtype object"),
        "lying": ({"q": _npy(np.zeros((N, NQ)))[:-8]}, "header says shape"),
        "newer": ({"fnftsm_result_format": _npy(np.array(2))}, "newer than this fnftsm reads"),
        "metadata_list": ({"metadata": _npy(np.array("[1, 2]"))}, "JSON object"),
        "bad_json": ({"metadata": _npy(np.array("{"))}, "not valid JSON"),
        "shape": ({"v": _npy(np.zeros((N, NV + 1)))}, "content is invalid"),
    }
    for name, (change, match) in cases.items():
        path = _rewrite(good, tmp_path / f"{name}.npz", change)
        with pytest.raises(ResultFileError, match=match) as info:
            Result.load(path)
        assert f"{name}.npz" in str(info.value), name
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ResultFileError, match=r"truncated\.npz"):
        Result.load(truncated)
    flipped = bytearray(_random_result().save(tmp_path / "c.npz", compress=True).read_bytes())
    flipped[len(flipped) // 3] ^= 0xFF  # corrupt deflate data: zlib.error or a CRC failure inside
    (tmp_path / "flipped.npz").write_bytes(bytes(flipped))
    with pytest.raises(ResultFileError, match=r"flipped\.npz"):
        Result.load(tmp_path / "flipped.npz")


def test_save_is_atomic_and_keeps_its_suffix(tmp_path: Path) -> None:
    """save('x.NPZ') writes x.NPZ; a failed save leaves the earlier file byte for byte and no temporary."""
    res = _random_result()
    assert res.save(tmp_path / "x.NPZ").name == "x.NPZ"
    assert not (tmp_path / "x.NPZ.npz").exists()
    target = res.save(tmp_path / "run.npz")
    before = target.read_bytes()
    bad = Result.from_arrays(res.t, res.q[:, :NV], res.v, metadata={"x": 1})
    bad.metadata["x"] = object()  # cannot be serialized: refused before the target is touched
    with pytest.raises(ParameterError):
        bad.save(target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz", "x.NPZ"]


def test_package_versions() -> None:
    """package_versions lists numpy's installed version and tolerates missing packages."""
    versions = package_versions()
    assert versions["numpy"] == np.__version__
    assert set(versions) == {"fnftsm", "numpy", "scipy", "pin", "python"}
    json.dumps(versions)

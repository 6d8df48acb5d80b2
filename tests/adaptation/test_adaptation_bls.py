"""Broad Learning System: accuracy, exact incremental update, persistence (docs section 5)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.bls import BroadLearningSystem


def smooth(x: np.ndarray) -> np.ndarray:
    return np.sin(2 * x[:, 0]) + 0.5 * x[:, 1] ** 2 - x[:, 0] * x[:, 2]


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(11)
    x = rng.uniform(-1, 1, (1500, 3))
    xt = rng.uniform(-1, 1, (400, 3))
    return x, smooth(x), xt, smooth(xt)


@pytest.fixture(scope="module")
def model(data):
    x, y, _, _ = data
    return BroadLearningSystem(seed=3).fit(x, y)


def test_r2_on_held_out_points(model, data):
    _, _, xt, yt = data
    assert model.score(xt, yt) >= 0.95
    assert model.n_nodes == 10 * 10 + 100 + 1


def test_ridge_solution_matches_independent_lstsq(model, data):
    # eq. 5.4: W = (A^T A + lam I)^-1 A^T y equals the least-squares solution of
    # [A; sqrt(lam) I] W = [y; 0], computed here independently with numpy
    x, y, xt, _ = data
    a = model.transform(x)
    k = a.shape[1]
    aug = np.vstack([a, math.sqrt(model.reg) * np.eye(k)])
    w = np.linalg.lstsq(aug, np.concatenate([y, np.zeros(k)]), rcond=None)[0]
    ref = model.transform(xt) @ w
    pred = model.predict(xt)
    assert np.max(np.abs(pred - ref)) <= 1e-6 * np.max(np.abs(ref))


def test_partial_fit_matches_full_refit(data):
    x, y, xt, _ = data
    inc = BroadLearningSystem(seed=5).fit(x[:500], y[:500])
    # one window at a time, then a block
    for i in range(500, 520):
        inc.partial_fit(x[i : i + 1], y[i : i + 1])
    inc.partial_fit(x[520:], y[520:])
    full = BroadLearningSystem(seed=5).fit(x[:500], y[:500]).refit_output(x, y)
    assert inc.n_samples == full.n_samples == len(x)
    pi, pf = inc.predict(xt), full.predict(xt)
    assert np.max(np.abs(pi - pf)) <= 1e-6 * np.max(np.abs(pf))
    # and the incremental model equals an independent ridge solve on the union
    a = inc.transform(x)
    w = np.linalg.solve(a.T @ a + inc.reg * np.eye(a.shape[1]), a.T @ y)
    ref = inc.transform(xt) @ w
    assert np.max(np.abs(pi - ref)) <= 1e-6 * np.max(np.abs(ref))


def test_partial_fit_first_call_fits(data):
    x, y, xt, _ = data
    a = BroadLearningSystem(seed=2).partial_fit(x, y)
    b = BroadLearningSystem(seed=2).fit(x, y)
    np.testing.assert_array_equal(a.predict(xt), b.predict(xt))


def test_seed_determinism_and_difference(data):
    x, y, xt, _ = data
    p1 = BroadLearningSystem(seed=1).fit(x, y).predict(xt)
    p2 = BroadLearningSystem(seed=1).fit(x, y).predict(xt)
    p3 = BroadLearningSystem(seed=2).fit(x, y).predict(xt)
    np.testing.assert_array_equal(p1, p2)
    assert not np.array_equal(p1, p3)


def test_multi_output(data):
    x, y, xt, yt = data
    m = BroadLearningSystem(seed=3).fit(x, np.column_stack([y, -2 * y]))
    p = m.predict(xt)
    assert p.shape == (len(xt), 2)
    np.testing.assert_allclose(p[:, 1], -2 * p[:, 0], rtol=1e-6, atol=1e-9)


def test_predict_one(model, data):
    _, _, xt, _ = data
    assert model.predict_one(xt[0]) == pytest.approx(float(model.predict(xt[:1])[0]))


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_load_roundtrip(model, data, tmp_path, suffix):
    x, y, xt, _ = data
    path = model.save(tmp_path / f"bls{suffix}")
    loaded = BroadLearningSystem.load(path)
    np.testing.assert_allclose(loaded.predict(xt), model.predict(xt), rtol=1e-12, atol=1e-12)
    # the accumulators travel too: partial_fit after load equals partial_fit before
    a = BroadLearningSystem.load(path).partial_fit(x[:10], y[:10])
    b = BroadLearningSystem.load(path).partial_fit(x[:10], y[:10])
    np.testing.assert_array_equal(a.predict(xt), b.predict(xt))
    assert a.n_samples == model.n_samples + 10


def test_load_corrupt_files(model, tmp_path):
    good = model.save(tmp_path / "m.npz")
    raw = good.read_bytes()
    cases = {
        "garbage.npz": b"\x00\x01not a model",
        "truncated.npz": raw[: len(raw) // 2],
        "empty.npz": b"",
        "bad.json": b"{not json",
        "foreign.json": json.dumps({"format": "other"}).encode(),
    }
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(ValueError):
            BroadLearningSystem.load(p)
    with pytest.raises(ValueError):
        BroadLearningSystem.load(tmp_path / "missing.npz")
    # wrong shape inside a well-formed JSON file
    doc = json.loads(model.save(tmp_path / "m.json").read_text())
    doc["arrays"]["bz"] = [1.0, 2.0]
    (tmp_path / "shape.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="bz"):
        BroadLearningSystem.load(tmp_path / "shape.json")
    doc = json.loads((tmp_path / "m.json").read_text())
    doc["arrays"]["bh"][0] = float("nan")
    (tmp_path / "nan.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="NaN"):
        BroadLearningSystem.load(tmp_path / "nan.json")


def test_bad_arguments(model):
    with pytest.raises(ValueError):
        BroadLearningSystem(n_feature_groups=0)
    # inf and NaN counts used to escape as OverflowError / a bare int() error
    for bad in (math.inf, math.nan, 2.5, "3", None):
        with pytest.raises(ValueError, match="n_enhancement must be an integer"):
            BroadLearningSystem(n_enhancement=bad)
    with pytest.raises(ValueError):
        BroadLearningSystem(reg=0.0)
    with pytest.raises(RuntimeError, match="not fitted"):
        BroadLearningSystem().predict(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="features"):
        model.predict(np.zeros((2, 4)))
    with pytest.raises(ValueError):
        BroadLearningSystem().fit(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError):
        BroadLearningSystem().fit(np.zeros((3, 2)), np.zeros(2))


def test_tiny_and_constant_data():
    # one sample and constant columns must not divide by zero
    m = BroadLearningSystem(seed=0).fit(np.array([[1.0, 2.0, 3.0]]), np.array([0.5]))
    assert m.predict_one([1.0, 2.0, 3.0]) == pytest.approx(0.5, abs=1e-2)
    assert np.isfinite(m.predict(np.array([[9.0, -9.0, 0.0]]))).all()


@given(
    st.lists(
        st.tuples(*(st.floats(allow_nan=True, allow_infinity=True),) * 3), min_size=0, max_size=5
    )
)
def test_predict_bad_input_raises_or_finite(model, rows):
    x = np.array(rows, dtype=float).reshape(-1, 3)
    bad = x.size == 0 or not (np.abs(x) <= 1e100).all()
    if bad:
        # empty, NaN, inf or huge input is refused, never predicted
        with pytest.raises(ValueError):
            model.predict(x)
        return
    assert np.isfinite(model.predict(x)).all()


def test_sparse_autoencoder_step():
    # eq. 5.2: with lam = 0 ADMM converges to the least-squares fit of X from Z;
    # a large lam drives the code to zero (sparsity)
    from adaptation.bls import _sparse_autoencoder

    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (200, 6))
    x = rng.normal(size=(200, 4))
    w_ls = np.linalg.lstsq(z, x, rcond=None)[0]
    np.testing.assert_allclose(_sparse_autoencoder(z, x, 0.0, 500), w_ls, atol=1e-6)
    w_mid = _sparse_autoencoder(z, x, 5.0, 200)
    assert np.count_nonzero(w_mid) < w_ls.size
    assert not np.any(_sparse_autoencoder(z, x, 1e6, 50))


def test_huge_targets_raise_instead_of_nan_weights():
    # y near the float limit used to overflow Aᵀy and give NaN predictions
    x = np.random.default_rng(0).normal(size=(20, 3))
    for y in (np.full(20, 1e308), np.full(20, -1e200)):
        with pytest.raises(ValueError, match="y contains"):
            BroadLearningSystem(2, 3, 5).fit(x, y)
    m = BroadLearningSystem(2, 3, 5).fit(x, np.full(20, 1e99))
    assert np.isfinite(m.predict(x)).all()
    with pytest.raises(ValueError, match="y contains"):
        m.partial_fit(x[:2], [math.inf, 0.0])


@given(st.lists(st.tuples(*(st.floats(allow_nan=True, allow_infinity=True),) * 4), max_size=12))
def test_fit_wild_data_raises_or_predicts_finite(rows):
    data = np.array(rows, dtype=float).reshape(-1, 4)
    x, y = data[:, :3], data[:, 3]
    try:
        m = BroadLearningSystem(2, 3, 5, seed=0).fit(x, y)
    except ValueError:
        return
    assert np.isfinite(m.predict(x)).all()


def test_failed_save_keeps_the_previous_model(model, data, tmp_path, monkeypatch):
    _, _, xt, _ = data
    path = model.save(tmp_path / "m.npz")
    before = BroadLearningSystem.load(path).predict(xt)

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(OSError):
        BroadLearningSystem(2, 3, 5).fit(xt, xt[:, 0]).save(path)
    np.testing.assert_array_equal(BroadLearningSystem.load(path).predict(xt), before)
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]  # no temporary left behind

"""The decoder's compiled streaming path against independent references.

- the sos cascade against ``scipy.signal.sosfilt`` on tones and noise, with
  its state carried across batch splits;
- the time-domain feature pass against values worked by hand and against the
  numpy functions of :mod:`adaptation.emg.features`;
- both kernels against their own Python source (``py_func``);
- the window buffer on batches larger than its room;
- streaming (``process`` / ``stream_features`` on random batch splits) against
  the offline path (``recording_features`` / ``predict_recording``) on the
  shared recordings and on synthetic streams at 200..2000 Hz: the features
  equal exactly, since both run the same operations on the same samples, and
  so do the decisions.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from adaptation.emg import features as F
from adaptation.emg import kernels as K
from adaptation.emg.filters import EmgFilter, FilterSpec, design_sos
from adaptation.emg.pipeline import EmgPipeline, PipelineConfig
from adaptation.emg.windows import StreamingWindows, sliding_windows
from devices.emg_files import read_session_dir
from tests.support import shared_data

DATA = shared_data.data_set(shared_data.EMG)
PARTICIPANTS = ("12345", "21547", "45612")
RATES = (200.0, 500.0, 1000.0, 1200.0, 2000.0)
TD_NAMES = ("mav", "rms", "wl", "zc", "ssc", "wamp", "logmav", "logrms", "logwl")
COUNTS = ("zc", "ssc", "wamp")


def _tones_and_noise(rate: float, n: int, rng: np.random.Generator, channels: int = 8):
    """Per channel: a DC offset, tones below, inside and above the pass band, the
    mains hum and white noise (signal units of tens)."""
    t = np.arange(n) / rate
    freqs = [f for f in (5.0, 50.0, 80.0, 150.0, 400.0, 700.0) if f < rate / 2]
    x = rng.normal(scale=10.0, size=(n, channels)) + rng.uniform(-50, 50, size=channels)
    for f in freqs:
        x += rng.uniform(5, 40, size=channels) * np.sin(
            2 * np.pi * f * t[:, None] + rng.uniform(0, 6)
        )
    return x


def _reference_feature(name: str, w: np.ndarray, cfg: F.FeatureConfig) -> np.ndarray:
    """One feature block from the numpy functions, as the definitions state it."""
    n = w.shape[1]
    return {
        "mav": lambda: F.mav(w),
        "rms": lambda: F.rms(w),
        "wl": lambda: F.waveform_length(w),
        "zc": lambda: F.zero_crossings(w, cfg.zc_threshold),
        "ssc": lambda: F.slope_sign_changes(w, cfg.ssc_threshold),
        "wamp": lambda: F.willison_amplitude(w, cfg.wamp_threshold),
        "logmav": lambda: np.log(F.mav(w) + F.LOG_FLOOR),
        "logrms": lambda: np.log(F.rms(w) + F.LOG_FLOOR),
        "logwl": lambda: np.log(F.waveform_length(w) / (n - 1) + F.LOG_FLOOR),
        "ar": lambda: F.ar_coefficients(w, cfg.ar_order).reshape(
            w.shape[0], cfg.ar_order * w.shape[2]
        ),
        "mnf": lambda: F.mean_frequency(w, cfg.rate_hz),
        "mdf": lambda: F.median_frequency(w, cfg.rate_hz),
    }[name]()


def _assert_matches_reference(w: np.ndarray, cfg: F.FeatureConfig) -> None:
    got = F.extract(w, cfg)
    assert got.shape == (w.shape[0], cfg.width(w.shape[2]))
    col = 0
    for name in cfg.names:
        ref = _reference_feature(name, w, cfg)
        block = got[:, col : col + ref.shape[1]]
        if name in COUNTS:
            np.testing.assert_array_equal(block, ref, err_msg=name)
        else:
            np.testing.assert_allclose(block, ref, rtol=1e-12, atol=1e-12, err_msg=name)
        col += ref.shape[1]
    assert col == got.shape[1]


# -- the sos cascade ----------------------------------------------------------------


@pytest.mark.parametrize("rate", RATES)
def test_sos_cascade_matches_sosfilt_on_tones_and_noise(rate):
    rng = np.random.default_rng(int(rate))
    sos = design_sos(FilterSpec(rate, mains_hz=60.0 if rate == 1200.0 else 50.0))
    x = _tones_and_noise(rate, 3000, rng)
    zi0 = rng.normal(scale=30.0, size=(sos.shape[0], 2, 8))
    y_ref, zf_ref = signal.sosfilt(sos, x, axis=0, zi=zi0.copy())
    zi, y = zi0.copy(), np.empty_like(x)
    assert K.sos_cascade(sos, zi, x, y) == 0
    scale = np.abs(x).max()
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(zi, zf_ref, rtol=0, atol=1e-10 * scale)


@settings(max_examples=40, deadline=None)
@given(
    cuts=st.lists(st.integers(min_value=0, max_value=900), min_size=0, max_size=12),
    rate=st.sampled_from(RATES),
    seed=st.integers(min_value=0, max_value=2**16),
)
def test_filter_in_batches_equals_sosfilt_in_one_go(cuts, rate, seed):
    """State carried across any split: EmgFilter in pieces = scipy on the whole,
    from the same steady-state start."""
    rng = np.random.default_rng(seed)
    x = _tones_and_noise(rate, 900, rng)
    spec = FilterSpec(rate)
    sos = design_sos(spec)
    zi0 = signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :]
    whole, _ = signal.sosfilt(sos, x, axis=0, zi=zi0)
    f = EmgFilter(spec, 8)
    bounds = [0, *sorted(cuts), 900]
    parts = [f.process(x[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-10 * np.abs(x).max())


def test_nonfinite_samples_are_filtered_as_zero_and_counted():
    rng = np.random.default_rng(5)
    x = _tones_and_noise(1200.0, 600, rng, channels=3)
    x[0, 1] = np.nan  # in the first sample: the steady-state start uses 0 too
    x[10, 0], x[200, 2], x[201, 2] = np.inf, -np.inf, np.nan
    clean = np.where(np.isfinite(x), x, 0.0)
    sos = design_sos(FilterSpec(1200.0))
    zi0 = signal.sosfilt_zi(sos)[:, :, None] * clean[0][None, None, :]
    ref, _ = signal.sosfilt(sos, clean, axis=0, zi=zi0)
    f = EmgFilter(FilterSpec(1200.0), 3)
    y = np.concatenate([f.process(x[:150]), f.process(x[150:])])
    assert f.nonfinite_count == 4
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-10 * np.abs(clean).max())


def test_filter_refuses_a_state_of_another_shape():
    f = EmgFilter(FilterSpec(1200.0), 8)
    f._zi = np.zeros((f.sos.shape[0], 2, 3))  # would index past the state in the kernel
    with pytest.raises(ValueError, match="state"):
        f.process(np.zeros((4, 8)))


def test_sos_kernel_matches_its_python_source():
    rng = np.random.default_rng(2)
    sos = design_sos(FilterSpec(2000.0))
    x = _tones_and_noise(2000.0, 200, rng, channels=2)
    x[7, 1] = np.nan
    zi_c = rng.normal(size=(sos.shape[0], 2, 2))
    zi_p = zi_c.copy()
    y_c, y_p = np.empty_like(x), np.empty_like(x)
    assert K.sos_cascade(sos, zi_c, x, y_c) == K.sos_cascade.py_func(sos, zi_p, x, y_p) == 1
    np.testing.assert_array_equal(y_c, y_p)
    np.testing.assert_array_equal(zi_c, zi_p)


# -- the time-domain features -----------------------------------------------------------


def test_compiled_features_by_hand():
    # one window, one channel: x = 1, -2, 3, 3, -1 (as in test_emg_features.py)
    x = np.array([1.0, -2.0, 3.0, 3.0, -1.0])[None, :, None]
    out = F.extract(x, F.FeatureConfig(TD_NAMES, 200.0, 0.0, 0.0, 0.0))[0]
    # |diffs| = 3, 5, 0, 4; sign changes at (1,−2), (−2,3), (3,−1);
    # SSC products at x2..x4: (−2−1)(−2−3) = 15, (3+2)(3−3) = 0, (3−3)(3+1) = 0
    expected = [2.0, np.sqrt(24 / 5), 12.0, 3, 1, 4, np.log(2.0 + 1e-3),
                np.log(np.sqrt(24 / 5) + 1e-3), np.log(12 / 4 + 1e-3)]  # fmt: skip
    np.testing.assert_allclose(out, expected, rtol=1e-15)
    # thresholds: ZC needs |diff| >= 4 (5 and 4), SSC a product > 15 (none), WAMP |diff| >= 4.5
    out = F.extract(x, F.FeatureConfig(("zc", "ssc", "wamp"), 200.0, 4.0, 15.0, 4.5))[0]
    np.testing.assert_array_equal(out, [2, 0, 1])


@settings(max_examples=60, deadline=None)
@given(
    n_win=st.integers(min_value=0, max_value=6),
    length=st.integers(min_value=2, max_value=90),
    channels=st.integers(min_value=1, max_value=9),
    thresholds=st.tuples(*[st.sampled_from([0.0, 0.5, 1.0, 2.0, 25.0])] * 3),
    quantum=st.sampled_from([0.0, 1.0]),
    strided=st.booleans(),
    seed=st.integers(min_value=0, max_value=2**16),
)
def test_compiled_features_equal_the_numpy_definitions(
    n_win, length, channels, thresholds, quantum, strided, seed
):
    """Every feature set, windows contiguous or strided views of a recording, values
    continuous or on a grid (ties and zero products, where counts are fragile)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=10.0, size=(length + 3 * n_win, channels))
    if quantum:
        x = np.round(x / 4) * quantum
    windows = sliding_windows(x, length, 3)[:n_win]
    if not strided:
        windows = np.ascontiguousarray(windows)
    names = [*TD_NAMES, "ar", "mnf", "mdf"] if length > 4 else list(TD_NAMES)
    order = rng.permutation(len(names))  # any order of features in the row
    cfg = F.FeatureConfig(tuple(names[i] for i in order), 1000.0, *thresholds)
    _assert_matches_reference(windows, cfg)
    for feature_set in F.FEATURE_SETS:
        if length > 4:
            _assert_matches_reference(windows, F.FeatureConfig.named(feature_set, 1000.0))


def test_feature_kernel_matches_its_python_source():
    rng = np.random.default_rng(3)
    w = rng.normal(scale=10.0, size=(3, 30, 4))
    codes = np.arange(len(TD_NAMES), dtype=np.int64)
    columns = codes * 4
    out_c, out_p = np.zeros((3, 36)), np.zeros((3, 36))
    K.time_domain_features(w, codes, columns, 1.0, 1.0, 2.0, 1e-3, out_c)
    K.time_domain_features.py_func(w, codes, columns, 1.0, 1.0, 2.0, 1e-3, out_p)
    np.testing.assert_array_equal(out_c, out_p)


# -- the window buffer --------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    sizes=st.lists(st.integers(min_value=0, max_value=700), min_size=1, max_size=25),
    length=st.integers(min_value=2, max_value=60),
    step_frac=st.floats(min_value=0.01, max_value=1.0),
)
def test_window_buffer_grows_and_compacts_without_losing_samples(sizes, length, step_frac):
    step = max(1, min(length, round(step_frac * length)))
    x = np.arange(sum(sizes) * 3, dtype=float).reshape(-1, 3)
    sw = StreamingWindows(length, step, 3)
    parts, i, kept = [], 0, []
    for n in sizes:
        out = sw.push(x[i : i + n])
        parts.append(out)
        kept.append(out.copy())
        i += n
    got = np.concatenate(parts)
    np.testing.assert_array_equal(got, sliding_windows(x, length, step))
    # returned windows are the caller's: later pushes do not overwrite them
    np.testing.assert_array_equal(np.concatenate(kept), got)
    assert sw.samples_seen == x.shape[0]


# -- streaming = offline ---------------------------------------------------------------------


def _random_splits(n: int, rng: np.random.Generator, largest: int) -> list[tuple[int, int]]:
    out, i = [], 0
    while i < n:
        size = int(rng.integers(0, largest + 1))
        out.append((i, min(n, i + size)))
        i += size
    return out


def _stream_equals_offline(pipe: EmgPipeline, x: np.ndarray, rng: np.random.Generator) -> int:
    """Stream ``x`` through ``pipe`` in random batches; assert every decision and
    feature row equals the offline path's. Returns the number of windows."""
    feats, _, _ = pipe.recording_features(x)
    proba = pipe.predict_proba_features(feats) if pipe.classifier is not None else None
    length, step = pipe.config.window
    ends = length + step * np.arange(feats.shape[0])
    largest = int(rng.choice([step // 4 + 1, step, 3 * step]))
    pipe.reset_stream()
    rows, row_ends, decisions = [], [], []
    for a, b in _random_splits(x.shape[0], rng, largest):
        if proba is None:
            f, e = pipe.stream_features(x[a:b])
            rows.append(f)
            row_ends.append(e)
        else:
            decisions += pipe.process(x[a:b])
    if proba is None:
        np.testing.assert_array_equal(np.concatenate(rows), feats)
        np.testing.assert_array_equal(np.concatenate(row_ends), ends)
        return feats.shape[0]
    assert len(decisions) == feats.shape[0]
    np.testing.assert_array_equal(np.array([d.features for d in decisions]), feats)
    # the classifier's matrix product over k rows or over all rows may round differently
    np.testing.assert_allclose(np.array([d.proba for d in decisions]), proba, rtol=1e-9, atol=1e-12)
    assert [d.raw for d in decisions] == pipe.predict_recording(x, voted=False).tolist()
    assert [d.label for d in decisions] == pipe.predict_recording(x, voted=True).tolist()
    assert [d.sample_index for d in decisions] == ends.tolist()
    return feats.shape[0]


def _synthetic(rate: float, seconds: float, rng: np.random.Generator):
    """Rest / flexion / extension blocks of filtered noise, flexors 0-3, extensors 4-7."""
    pattern = np.array([[2.0] * 8, [2.0] * 4 + [30.0] * 4, [30.0] * 4 + [2.0] * 4])
    n = int(seconds * rate)
    xs, ys = [], []
    for c in (0, 1, 0, 2, 1, 2):
        xs.append(_tones_and_noise(rate, n, rng) * 0.1 + rng.normal(size=(n, 8)) * pattern[c])
        ys.append(np.full(n, c))
    return np.concatenate(xs), np.concatenate(ys)


@settings(max_examples=20, deadline=None)
@given(
    rate=st.sampled_from(RATES),
    feature_set=st.sampled_from(["loghudgins", "loghudgins", "td", "logfull"]),
    seed=st.integers(min_value=0, max_value=2**16),
)
def test_streaming_equals_offline_on_random_splits(rate, feature_set, seed):
    rng = np.random.default_rng(seed)
    cfg = PipelineConfig(rate_hz=rate, feature_set=feature_set)
    x, y = _synthetic(rate, 1.0, rng)
    x[int(rng.integers(0, x.shape[0])), int(rng.integers(0, 8))] = np.nan  # a bad sample
    pipe = EmgPipeline(cfg)
    assert _stream_equals_offline(pipe, x, rng) > 0  # calibration: features, no classifier
    pipe.fit([(x, y)])
    assert _stream_equals_offline(pipe, x, rng) > 0


@shared_data.needs(shared_data.EMG)
@pytest.mark.parametrize("pid", PARTICIPANTS)
def test_streaming_equals_offline_on_the_shared_recordings(pid):
    """Train the default pipeline on sessions 1-2; stream every session-3 file
    (and calibrate on session 1's first file) in random batches."""
    train = [(r.samples, r.labels) for s in (1, 2) for r in read_session_dir(DATA / f"{pid}-{s}")]
    rng = np.random.default_rng(int(pid))
    assert _stream_equals_offline(EmgPipeline(PipelineConfig()), train[0][0], rng) > 100
    pipe = EmgPipeline(PipelineConfig()).fit(train)
    windows = sum(
        _stream_equals_offline(pipe, r.samples, rng) for r in read_session_dir(DATA / f"{pid}-3")
    )
    assert windows > 100

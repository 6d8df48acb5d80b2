"""Mirror-square model: features on synthetic speed profiles, laps, inputs, live damping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptation.state import AdaptState
from devices.base import Sample
from levels import base as levels_base
from levels.base import NO_INPUT, InputState
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.geometry import point_at, pointer_to_impaired, progress
from levels.mirror_square.model import MirrorSquareLevel, adjustment_delay

HZ = 240
DT = 1.0 / HZ
ADAPT = AdaptState(damping=(0.008, 0.005))

REQUIRED = (
    "dissimilarity_mean",
    "adjustment_delay_s",
    "mean_velocity_error",
    "peak_velocity_error",
    "n_peaks_error",
    "force_difference_n",
    "position_error_mm",
    "sparc_impaired",
    "sparc_healthy",
    "damping_impaired",
)


def _level(**kw: object) -> MirrorSquareLevel:
    level = MirrorSquareLevel(MirrorSquareConfig(**kw))  # type: ignore[arg-type]
    level.reset(seed=0)
    return level


def _feed(level: MirrorSquareLevel, speed_h, speed_i, seconds: float) -> list:
    """Drive the level with samples moving along +x at the given speed profiles (mm/s)."""
    results = []
    for n in range(1, round(seconds * HZ) + 1):
        t = n * DT
        vh, vi = speed_h(t) / 1000.0, speed_i(t) / 1000.0
        s = Sample.make(t, (-0.1, -0.1, 0.1, -0.1), (vh, 0.0, -vi, 0.0), (1.0, 0.0, 0.5, 0.0))
        results.append(level.step(s, NO_INPUT, ADAPT, DT))
    return results


def test_spec_is_registered() -> None:
    spec = levels_base.get("mirror-square")
    assert spec.control_hz == 240 and spec.control_hz % 60 == 0
    assert spec.parameters()["healthy_damping"].live
    assert spec.parameters()["condition"].choices == ("unassisted", "fixed-step", "bls", "sweep")


def test_window_features_of_synthetic_profiles() -> None:
    level = _level(speed_filter_hz=0.0, condition="unassisted")
    # healthy: 100 + 50 sin(2π 3 t): 3 peaks per 1 s window, mean 100, max 150
    # impaired: constant 80 mm/s: no interior peak
    res = _feed(level, lambda t: 100 + 50 * math.sin(2 * math.pi * 3 * t), lambda t: 80.0, 3.0)
    assert len(level.windows) == 3
    w = level.windows[1]
    assert w["mean_h"] == pytest.approx(100.0, abs=0.5)
    assert w["peak_h"] == pytest.approx(150.0, abs=0.1)
    assert w["peaks_h"] == 3
    assert (w["mean_i"], w["peak_i"], w["peaks_i"]) == pytest.approx((80.0, 80.0, 0))
    assert w["L"] > 0
    # signals to the engine in mm/s; none during the settling first window
    assert res[10].perf.signals == {}
    assert res[-1].perf.signals["speed_impaired"] == pytest.approx(80.0)
    m = level.metrics()
    assert m["mean_velocity_error"] == pytest.approx(20.0, abs=0.5)
    assert m["peak_velocity_error"] == pytest.approx(70.0, abs=0.2)
    assert m["n_peaks_error"] == pytest.approx(3.0)
    assert m["force_difference_n"] == pytest.approx(0.5)
    assert m["damping_impaired"] == 0.005  # from the adapt state's damping channel


def test_equal_sides_have_zero_dissimilarity() -> None:
    level = _level(speed_filter_hz=0.0)
    prof = lambda t: 120 + 40 * math.sin(2 * math.pi * 2 * t)  # noqa: E731
    _feed(level, prof, prof, 2.0)
    assert all(w["L"] == pytest.approx(0.0, abs=1e-12) for w in level.windows)


def test_speed_filter_smooths_ripple() -> None:
    ripple = lambda t: 100 + 10 * math.sin(2 * math.pi * 40 * t)  # noqa: E731
    raw = _level(speed_filter_hz=0.0)
    _feed(raw, ripple, ripple, 2.0)
    filt = _level(speed_filter_hz=5.0)
    _feed(filt, ripple, ripple, 2.0)
    # a 40 Hz ripple of ±10 mm/s: 2-pole 5 Hz low-pass leaves ±10/(1+(40/5)²) ≈ ±0.15
    assert raw.windows[1]["peak_h"] > 108.0  # sampled at 240 Hz: 100 + 10 sin 60°
    assert filt.windows[1]["peak_h"] < 100.6
    assert filt.windows[1]["mean_h"] == pytest.approx(100.0, abs=0.3)


def test_metrics_have_the_required_keys_first() -> None:
    level = _level()
    _feed(level, lambda t: 100.0, lambda t: 90.0, 1.0)
    m = level.metrics()
    assert tuple(m)[: len(REQUIRED)] == REQUIRED


def test_laps_and_symmetry_time_and_score() -> None:
    level = _level(symmetry_tol_mm=5.0)
    a = level.a
    # both handles go round their mirrored paths in 2 s per lap, perfectly mirrored
    n = 2 * HZ
    events = []
    for lap in range(3):
        for k in range(1, n + 1):
            s_arc = (lap + k / n) * 8 * a
            x, y = point_at(s_arc, a)
            sample = Sample.make((lap * n + k) * DT, (x, y, -x, y), (0, 0, 0, 0), (0, 0, 0, 0))
            events += level.step(sample, NO_INPUT, ADAPT, DT).events
    assert (level.laps_h, level.laps_i, level.laps) == (3, 3, 3)
    assert [e.data["side"] for e in events if e.kind == "lap"].count("impaired") == 3
    assert level.time_in_symmetry == pytest.approx(6.0, abs=DT)
    assert level.score == pytest.approx(10 * 6.0 + 100 * 3, abs=0.1)


def test_progress_is_clockwise_arc_length() -> None:
    a = 0.1
    for s in np.linspace(0.0, 8 * a, 33)[:-1]:
        x, y = point_at(float(s), a)
        assert progress(x, y, a) == pytest.approx(float(s), abs=1e-12)


def test_invalid_sample_gives_invalid_perf() -> None:
    level = _level()
    bad = Sample.make(DT, (math.nan, 0, 0, 0), (0, 0, 0, 0), (0, 0, 0, 0))
    assert not level.step(bad, NO_INPUT, ADAPT, DT).perf.valid
    assert not level.step(None, NO_INPUT, ADAPT, DT).perf.valid


def test_device_command_damping_per_dof_and_live_healthy_damping() -> None:
    level = _level()
    _feed(level, lambda t: 50.0, lambda t: 50.0, 0.1)
    assert level.device_command().damping.tolist() == [0.008, 0.008, 0.005, 0.005]
    level.set_live_parameter("healthy_damping", 0.012)
    assert level.device_command().damping.tolist() == [0.012, 0.012, 0.005, 0.005]
    with pytest.raises(ValueError, match="out of range"):
        level.set_live_parameter("healthy_damping", 0.5)
    with pytest.raises(KeyError):
        level.set_live_parameter("side_mm", 100.0)
    assert level.k_healthy == 0.012


def test_a_live_change_mirrored_into_the_channel_is_one_challenge_event() -> None:
    level = _level()
    level.step(None, NO_INPUT, ADAPT, DT)
    level.set_live_parameter("healthy_damping", 0.012)
    moved = AdaptState(damping=(0.012, 0.005))  # the session moves the channel's element too
    events = [e for _ in range(3) for e in level.step(None, NO_INPUT, moved, DT).events]
    assert [e.data for e in events if e.kind == "challenge"] == [{"healthy_damping": 0.012}]
    # a pin of the whole channel (a new healthy value) is a challenge change of its own
    events = level.step(None, NO_INPUT, AdaptState(damping=(0.010, 0.005)), DT).events
    assert [e.data for e in events if e.kind == "challenge"] == [{"healthy_damping": 0.010}]
    assert level.k_healthy == 0.010


def test_the_sweep_holds_the_healthy_damping_fixed() -> None:
    level = _level(condition="sweep")
    with pytest.raises(ValueError, match="pre-train sweep"):
        level.set_live_parameter("healthy_damping", 0.012)
    assert level.k_healthy == MirrorSquareConfig().healthy_damping


def test_human_inputs_mouse_spring_is_capped_and_keys_drive_healthy() -> None:
    level = _level(mouse_force_cap=1.0, key_force=2.0)
    # pointer far to the right of the impaired handle: the spring saturates at the cap
    f = level.human_effort(InputState(pointer=(0.99, 0.5), keys=frozenset({"w"})), None)
    assert math.hypot(f[2], f[3]) == pytest.approx(1.0)
    assert f[2] > 0 and (f[0], f[1]) == (0.0, 2.0)
    # a virtual player's forces win where they are finite
    f = level.human_effort(NO_INPUT, np.array([0.1, 0.2, np.nan, np.nan]))
    assert f.tolist() == [0.1, 0.2, 0.0, 0.0]
    # the pointer maps onto the impaired square drawn on the right half
    x, y = pointer_to_impaired(0.75, 0.52, level.a)
    assert (x, y) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_adjustment_delay_of_a_decaying_series() -> None:
    t = np.arange(1, 61, dtype=float)
    v = 10.0 * np.exp(-t / 5.0) + 1.0
    d = adjustment_delay(t, v)
    # noise-free: steady level μ = 1, start level L0 = mean of the first 5 windows ≈ 6.71;
    # band μ + 0.1 (L0 − μ) ≈ 1.57: 10 e^{-t/5} ≤ 0.571 at t = 5 ln(17.5) ≈ 14.3 s, and the
    # centred 5-window mean of the convex decay lies slightly above it
    assert 14.0 <= d <= 16.0
    # already steady: no measurable adjustment is None, not 0 s
    assert adjustment_delay(t, np.full(60, 2.0)) is None
    assert math.isnan(adjustment_delay(t[:5], v[:5]))


def test_adjustment_delay_of_a_noisy_step_has_no_smoothing_lag() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(1, 121, dtype=float)
    step = np.where(t <= 20.0, 10.0, 3.0) + rng.normal(0.0, 1.0, t.size)
    d = adjustment_delay(t, step)
    # the drop happens at 20 s; a centred 5-window mean resolves it within 2 windows
    # (a trailing mean would report it 2 windows late)
    assert 20.0 <= d <= 23.0
    # the same drop in a shorter trial: the figure does not depend on the trial length
    assert adjustment_delay(t[:60], step[:60]) == pytest.approx(d, abs=1.0)


def test_adjustment_delay_start_level_is_taken_before_the_damping_moved() -> None:
    # a law that corrects within its first decisions: the start level must be the windows
    # before it acted, else the corrected windows dilute it and the drop goes unseen
    rng = np.random.default_rng(6)
    t = np.arange(1, 91, dtype=float)
    v = np.where(t <= 2.0, 6.0, 3.0) + rng.normal(0.0, 0.5, t.size)
    assert 2.0 <= adjustment_delay(t, v, start_windows=2) <= 5.0


def test_adjustment_delay_of_noise_without_a_drop_is_none() -> None:
    # a series that never improves (e.g. unassisted) gets no delay, however noisy its windows
    rng = np.random.default_rng(5)
    t = np.arange(1, 91, dtype=float)
    for scale in (0.1, 1.0, 3.0):
        v = 6.0 + scale * np.abs(rng.standard_normal(t.size))
        assert adjustment_delay(t, v) is None, scale
    # a drop smaller than the noise of a 5-window mean is not an adjustment either
    v = np.where(t <= 10.0, 6.3, 6.0) + rng.normal(0.0, 1.0, t.size)
    assert adjustment_delay(t, v) is None


def test_an_instant_adjustment_is_zero_and_never_is_none() -> None:
    """An adjustment "at once" and "never" differ. A noise-free series 10, 1, 1, ... with the
    start level from the first 2 windows: L0 = 5.5, steady μ = 1, band μ + 0.1·4.5 = 1.45.
    Centred 5-window means: (10+1+1)/3 = 4, 13/4 = 3.25, 14/5 = 2.8, then 1.0, so the first
    window in the band is the fourth: delay t[3] = 4 s. A flat series gives None."""
    t = np.arange(1, 41, dtype=float)
    v = np.ones(40)
    v[0] = 10.0
    assert adjustment_delay(t, v, start_windows=2) == pytest.approx(4.0)
    assert adjustment_delay(t, np.ones(40)) is None


def test_stroke_sparc_smooth_vs_jerky() -> None:
    from array import array

    from adaptation.performance import sparc
    from levels.mirror_square.geometry import min_jerk
    from levels.mirror_square.model import stroke_sparc

    tau = np.linspace(0.0, 1.0, HZ)
    bell = np.array([min_jerk(float(u))[1] for u in tau]) * 200.0
    # a jerky stroke: the same distance in three submovements
    sub = np.concatenate([np.array([min_jerk(float(u))[1] for u in tau[::3]])] * 3)[:HZ] * 200
    speeds = array("d", np.concatenate([bell, bell, sub]).tolist())
    smooth = stroke_sparc(speeds, [0, HZ, 2 * HZ], HZ)
    assert smooth == pytest.approx(sparc(bell, HZ))
    both = stroke_sparc(speeds, [0, HZ, 2 * HZ, 3 * HZ], HZ)
    assert both < smooth  # the jerky stroke pulls the mean down
    assert math.isnan(stroke_sparc(speeds, [0], HZ))


def test_gamepad_sticks_drive_both_handles() -> None:
    level = _level(stick_force=3.0)
    f = level.human_effort(InputState(axes={"lx": 0.5, "ly": -1.0, "rx": 1.0, "ry": 0.25}), None)
    assert f.tolist() == pytest.approx([3.0, 0.75, 1.5, -3.0])

"""hypothesis over every law: NaN, inf, empty and out-of-range inputs never reach the state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.aan import AssistanceAsNeeded, AssistanceAsNeededLaw
from adaptation.bls import BroadLearningSystem
from adaptation.challenge import ChallengePointLaw
from adaptation.damping import DampingLaw, DampingParams, FeatureNormalizer
from adaptation.engine import AdaptationEngine, Performance
from adaptation.state import ChannelSpec, ChannelSpecs
from adaptation.torque_tracking import TorqueEvaluationLaw, TorqueTrackingLaw, TorqueTrackingParams

wild = st.floats(allow_nan=True, allow_infinity=True)
maybe = st.one_of(st.none(), wild)

SPECS = ChannelSpecs(
    difficulty=ChannelSpec(("r0", "k"), (0.0, 0.0), (1.0, 3.0), (1.0, 3.0)),
    transparency=ChannelSpec(("mcp", "pip"), (0.0, 0.0), (1.0, 1.0), (1.0, 1.0)),
    assistance=ChannelSpec(("mcp", "pip"), (-1.0, -1.0), (1.0, 1.0), (0.0, 0.0)),
    damping=ChannelSpec(("h", "i"), (0.001, 0.001), (0.015, 0.015), (0.004, 0.005)),
)


@pytest.fixture(scope="module")
def damping_model():
    rng = np.random.default_rng(0)
    f = np.abs(rng.normal(100, 30, (80, 3)))
    norm = FeatureNormalizer().fit(f)
    x = rng.normal(size=(80, 3))
    model = BroadLearningSystem(3, 5, 20, seed=1).fit(x, 0.002 * np.tanh(x[:, 0]))
    return model, norm


def _finite_state(eng: AdaptationEngine) -> None:
    for values in eng.state.as_dict().values():
        assert all(math.isfinite(v) for v in values)


ticks = st.lists(st.tuples(wild, wild, maybe, st.booleans(), wild, wild), min_size=0, max_size=80)


def _perf(e0, e1, outcome, valid, h, i) -> Performance:
    return Performance(
        error=(e0, e1),
        signals={"speed_healthy": h, "speed_impaired": i},
        trial_outcome=outcome,
        valid=valid,
    )


@given(ticks)
def test_all_laws_together_never_nan(damping_model, rows):
    model, norm = damping_model
    tt = TorqueTrackingLaw(TorqueTrackingParams(window_s=0.05))
    damp = DampingLaw(DampingParams(window_s=0.05, num_substeps=2), model=model, normalizer=norm)
    eng = AdaptationEngine(
        SPECS,
        laws={"difficulty": tt, "transparency": tt, "assistance": tt, "damping": damp},
    )
    for row in rows:
        eng.update(_perf(*row), 0.01)
        _finite_state(eng)
    for entry in damp.history:
        for key in ("dissimilarity", "dk_raw", "dk", "k_to"):
            if key in entry:
                assert math.isfinite(entry[key])


@given(ticks, st.integers(0, 2**32 - 1))
def test_evaluation_aan_challenge_never_nan(rows, seed):
    ev = TorqueEvaluationLaw(TorqueTrackingParams(), np.random.default_rng(seed))
    aan = AssistanceAsNeededLaw(AssistanceAsNeeded(m_full=0), n_channels=2)
    cp = ChallengePointLaw(index=0)
    for laws in (
        {"difficulty": ev, "transparency": ev, "assistance": ev},
        {"assistance": aan, "difficulty": cp},
    ):
        eng = AdaptationEngine(SPECS, laws=laws)
        for row in rows:
            eng.update(_perf(*row), 0.01)
            _finite_state(eng)
    assert all(0.0 <= a <= 1.0 for a in aan.aan.current_alphas)


@given(st.lists(st.tuples(wild, wild), max_size=20))
def test_damping_law_empty_signals(rows):
    # perf without the speed signals (or with garbage) never moves the damping
    law = DampingLaw(DampingParams(window_s=0.03, method="fixed-step"))
    eng = AdaptationEngine(SPECS, laws={"damping": law})
    for h, _ in rows:
        eng.update(Performance(signals={"speed_healthy": h}), 0.01)
    assert eng.state.damping == (0.004, 0.005)


# -- every public measure and law function: a clear ValueError or a finite output ------

from adaptation import aan as _aan  # noqa: E402
from adaptation import damping as _damping  # noqa: E402
from adaptation import performance as _pm  # noqa: E402
from adaptation import torque_tracking as _tt  # noqa: E402

_CP = ChallengePointLaw()
_NORM = FeatureNormalizer().fit(np.array([[1.0, 2.0, 0.0], [3.0, 5.0, 2.0], [2.0, 9.0, 1.0]]))

FUNCTIONS = {
    "amplitude": (lambda a: _tt.amplitude(a[0], a[1]), 2),
    "frequency": (lambda a: _tt.frequency(a[0], a[1], a[2]), 3),
    "mtanh": (lambda a: _tt.mtanh(a[0], TorqueTrackingParams()), 1),
    "mtanh_params": (
        lambda a: _tt.mtanh(
            a[0], TorqueTrackingParams(g_guide=a[1], g_aug=a[2], e0=a[3], kappa_m=a[4])
        ),
        5,
    ),
    "visibility": (lambda a: _tt.visibility(a[0], a[1], a[2]), 3),
    "feedforward": (lambda a: _tt.feedforward_motor_position(*a), 5),
    "dissimilarity": (lambda a: _pm.dissimilarity(a[:2], a[2:]), 4),
    "normalized_metric": (lambda a: _pm.normalized_metric(*a), 3),
    "repetition_performance": (lambda a: _pm.repetition_performance(*a), 3),
    "kinematic_features": (lambda a: _pm.kinematic_features(a[1:], a[0]), 6),
    "sparc": (lambda a: _pm.sparc(a[1:], a[0]), 9),
    "quat_error_rpy": (lambda a: _aan.quat_error_rpy(a[:4], a[4:]), 8),
    "spectral_radius": (lambda a: _aan.spectral_radius(*a), 4),
    "is_discretely_stable": (lambda a: float(_aan.is_discretely_stable(*a)), 4),
    "active_constraint": (
        lambda a: _aan.active_constraint(
            a[0:3], a[3:6], a[6:10], a[10:13], a[13:16], a[16:20], a[20]
        ),
        21,
    ),
    "fixed_step_delta": (lambda a: _damping.fixed_step_delta(a[:3], a[3:6], a[6]), 7),
    "saturate": (lambda a: _damping.saturate(a[0], a[1]), 2),
    "log_interpolation": (lambda a: _damping.log_interpolation(a[0], a[1], 4, a[2]), 3),
    "normalize_pair": (lambda a: _damping.normalize_pair(a[:3], a[3:], None), 6),
    "normalize_pair_fitted": (lambda a: _damping.normalize_pair(a[:3], a[3:], _NORM), 6),
    "sweep_schedule": (lambda a: _damping.sweep_schedule(a[0], a[1], abs(a[2]) + 1e-4, 1.0), 3),
    "build_training_set": (
        lambda a: _damping.build_training_set([a[:3]], [a[3:6]], [a[6]], a[7]),
        8,
    ),
    "least_dissimilarity": (lambda a: _damping.least_dissimilarity_damping(a[:3], a[3:]), 6),
    "challenge_step": (lambda a: _CP.next_difficulty(a[0], a[1]), 2),
}


def _flat(out):
    if isinstance(out, (tuple, list)):
        return [v for x in out for v in _flat(x)]
    return list(np.ravel(np.asarray(out, dtype=float)))


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
@given(data=st.data())
def test_public_function_raises_or_is_finite(name, data):
    fn, n = FUNCTIONS[name]
    args = data.draw(st.lists(wild, min_size=n, max_size=n))
    try:
        out = fn(args)
    except ValueError:
        return
    values = _flat(out)
    if name == "spectral_radius":  # +inf: an overflowing radius, i.e. violently unstable
        assert all(v >= 0 and not math.isnan(v) for v in values), (args, out)
        return
    assert all(math.isfinite(v) for v in values), (name, args, out)


# -- law settings from a therapist or a settings file: ValueError or a working law ------

from adaptation.aan import ConstraintGains  # noqa: E402

wild_num = st.one_of(wild, st.integers(-(2**70), 2**70))


@given(st.lists(wild_num, min_size=11, max_size=11))
def test_law_settings_raise_or_work(v):
    makers = [
        lambda: TorqueTrackingLaw(
            TorqueTrackingParams(
                window_s=v[0],
                kappa_r=v[1],
                kappa_k=v[2],
                k0=v[3],
                g_guide=v[4],
                g_aug=v[5],
                e0=v[6],
                kappa_t=v[7],
                k_t=v[8],
                kappa_m=v[9],
            ),
            n_joints=2,
        ),
        lambda: DampingLaw(
            DampingParams(
                window_s=v[0],
                fixed_step=v[1],
                dk_limit=v[2],
                c=v[3],
                num_substeps=v[10],
                decay=v[4],
                threshold=v[5],
                k_min=v[6],
                k_max=v[7],
                method="fixed-step",
            )
        ),
        lambda: ChallengePointLaw(v[0], v[1], lower=v[2], upper=v[3], rate_window=v[10]),
        lambda: AssistanceAsNeededLaw(
            AssistanceAsNeeded(
                n_reps=v[10],
                lam=v[0],
                m_full=v[9],
                s_max=v[1],
                s_min=v[2],
                prior_performance=v[3],
            ),
            gain=v[4],
        ),
    ]
    for make in makers:
        try:
            law = make()
        except ValueError:
            continue
        eng = AdaptationEngine(SPECS, laws=dict.fromkeys(("difficulty", "damping"), law))
        eng.set_law("assistance", law)
        for j in range(30):
            eng.update(_perf(0.1 * j, -0.2, 1.0 if j % 7 == 6 else None, True, j % 5, 2.0), 0.01)
            _finite_state(eng)
    try:
        g = ConstraintGains(*v[:6])
    except ValueError:
        return
    assert all(
        math.isfinite(getattr(g, f)) and getattr(g, f) >= 0 for f in ("k_t", "b_t", "tau_max")
    )


def test_huge_counts_are_refused_not_allocated():
    # a mistyped count must not allocate without limit (or overflow a C size)
    with pytest.raises(ValueError, match="num_substeps"):
        DampingParams(num_substeps=2**70)
    with pytest.raises(ValueError, match="rate_window"):
        ChallengePointLaw(rate_window=2**70)
    with pytest.raises(ValueError, match="n_joints"):
        TorqueTrackingLaw(n_joints=10**9)
    with pytest.raises(ValueError, match="n_channels"):
        AssistanceAsNeededLaw(n_channels=10**9)
    with pytest.raises(ValueError, match="n_enhancement"):
        BroadLearningSystem(n_enhancement=10**7)
    with pytest.raises(ValueError, match="n_reps"):
        AssistanceAsNeeded(n_reps=math.inf)

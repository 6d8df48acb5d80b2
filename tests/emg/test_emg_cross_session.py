"""Cross-session accuracy on the shared recordings: train on sessions 1-2, test on 3.

The default pipeline must reach at least the balanced accuracy of the LDA
baseline (LDA on the classic per-channel MAV/WL/ZC/SSC features, the data's
README baseline) on every participant, and on average beat scikit-learn's
random forest on those classic features. Every pipeline goes through the same
vote, so the comparison is of features and classifiers. To keep the test
fast, every second training window is used (a fixed, seeded subsample).
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptation.emg.evaluate import balanced_accuracy, confusion_matrix
from adaptation.emg.pipeline import EmgPipeline, PipelineConfig
from devices.emg_files import read_session_dir
from tests.support import shared_data

DATA = shared_data.data_set(shared_data.EMG)
PARTICIPANTS = ("12345", "21547", "45612")

pytestmark = shared_data.needs(shared_data.EMG)


def _session(pid: str, s: int):
    return [(r.samples, r.labels) for r in read_session_dir(DATA / f"{pid}-{s}")]


def _score(config: PipelineConfig, train, test) -> float:
    pipe = EmgPipeline(config)
    X, y = [], []
    for samples, labels in train:
        f, lab, pure = pipe.recording_features(samples, labels)
        X.append(f[pure])
        y.append(lab[pure])
    pipe.fit_features(np.concatenate(X)[::2], np.concatenate(y)[::2])
    true, dec = [], []
    for samples, labels in test:
        _, lab, _ = pipe.recording_features(samples, labels)
        true.append(lab)
        dec.append(pipe.predict_recording(samples)[: lab.size])
    return balanced_accuracy(confusion_matrix(np.concatenate(true), np.concatenate(dec), 3))


@pytest.fixture(scope="module")
def scores() -> dict[str, np.ndarray]:
    configs = {
        "default": PipelineConfig(),
        "lda": PipelineConfig(classifier="lda", feature_set="hudgins"),
        "rf": PipelineConfig(classifier="rf", feature_set="hudgins"),
    }
    out: dict[str, list[float]] = {k: [] for k in configs}
    for pid in PARTICIPANTS:
        train = _session(pid, 1) + _session(pid, 2)
        test = _session(pid, 3)
        for name, cfg in configs.items():
            out[name].append(_score(cfg, train, test))
    return {k: np.array(v) for k, v in out.items()}


def test_default_pipeline_at_least_lda_on_every_participant(scores):
    assert np.all(scores["default"] >= scores["lda"]), scores
    assert np.all(scores["lda"] > 0.8)  # the baseline itself works (README: 0.83-0.97)


def test_default_pipeline_beats_random_forest_on_classic_features_on_average(scores):
    assert scores["default"].mean() > scores["rf"].mean(), scores

"""The sEMG decoding pipeline: filter → windows → features → scaling and
reduction → classifier → vote, offline (training, evaluation) and streaming.

- Offline, :meth:`EmgPipeline.fit` takes labelled recordings (each filtered
  on its own, so no window spans two recordings) and trains the scaler, the
  reduction and the classifier.
- Online, :meth:`EmgPipeline.partial_fit` keeps training the classifier on
  new labelled windows (calibration reps) without a refit; the scaler and
  the reduction stay as fitted, so earlier decisions stay comparable.
- Streaming, :meth:`EmgPipeline.process` takes each batch of raw samples
  (n, channels) as it arrives and returns the decisions of the windows it
  completed, through a stateful filter, window buffer and vote.

:meth:`EmgPipeline.save` writes one ``.npz`` file of plain arrays plus the
configuration as JSON text (no pickle); :meth:`EmgPipeline.load` reads it back
and raises :class:`PipelineFileError` (one line) when it is missing or corrupt.
"""

from __future__ import annotations

import importlib
import json
import zipfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from adaptation.emg.classifiers import (
    CLASSIFIERS,
    TRAINING_MODULES,
    Classifier,
    classifier_from_arrays,
    make_classifier,
)
from adaptation.emg.features import FEATURE_SETS, FeatureConfig, extract
from adaptation.emg.filters import EmgFilter, FilterSpec, filter_recording
from adaptation.emg.vote import make_vote
from adaptation.emg.windows import StreamingWindows, sliding_windows, window_labels, window_samples

FORMAT = "motortrain-emg-pipeline"
FORMAT_VERSION = 1
REDUCTIONS = ("none", "pca", "lda")
#: The default classifier and feature set, chosen by the cross-session
#: measurement in docs/emg-trigger.md.
DEFAULT_CLASSIFIER = "lda"
DEFAULT_FEATURE_SET = "loghudgins"


class PipelineFileError(ValueError):
    """A saved pipeline that is missing, unreadable or not one of ours."""


@dataclass(frozen=True)
class PipelineConfig:
    """Every setting of the pipeline (all saved with the model).

    Attributes:
        rate_hz: sample rate, Hz.
        n_channels: EMG channels.
        window_s, step_s: window length and step, s (200 ms / 50 ms).
        feature_set: a name of :data:`adaptation.emg.features.FEATURE_SETS`.
        zc_threshold, ssc_threshold, wamp_threshold: feature thresholds, signal units.
        ar_order: AR coefficients per channel.
        highpass_hz, lowpass_hz, mains_hz, notch_q, filter_order: the pre-filter.
        reduction: ``none``, ``pca`` (keep ``pca_variance`` of the variance) or
            ``lda`` (project on the K − 1 discriminant axes).
        classifier: a name of :data:`adaptation.emg.classifiers.CLASSIFIERS`.
        epochs: passes over the training windows for the online learners.
        vote, vote_n: ``majority`` of the last n decisions or ``hysteresis``
            of n consecutive ones; n = 1 passes decisions through.
        train_pure_only: train only on windows with a single label.
        seed: seed of every random draw (forests).
        n_classes: classes 0..n_classes−1.
    """

    rate_hz: float = 200.0
    n_channels: int = 8
    window_s: float = 0.200
    step_s: float = 0.050
    feature_set: str = DEFAULT_FEATURE_SET
    zc_threshold: float = 1.0
    ssc_threshold: float = 1.0
    wamp_threshold: float = 2.0
    ar_order: int = 4
    highpass_hz: float = 20.0
    lowpass_hz: float = 450.0
    mains_hz: float = 50.0
    notch_q: float = 30.0
    filter_order: int = 4
    reduction: str = "none"
    pca_variance: float = 0.99
    classifier: str = DEFAULT_CLASSIFIER
    epochs: int = 1
    vote: str = "majority"
    vote_n: int = 3
    train_pure_only: bool = True
    seed: int = 0
    n_classes: int = 3

    def __post_init__(self) -> None:
        if self.feature_set not in FEATURE_SETS:
            raise ValueError(
                f"unknown feature set {self.feature_set!r}; known: {', '.join(FEATURE_SETS)}"
            )
        if self.classifier not in CLASSIFIERS:
            raise ValueError(
                f"unknown classifier {self.classifier!r}; known: {', '.join(CLASSIFIERS)}"
            )
        if self.reduction not in REDUCTIONS:
            raise ValueError(f"unknown reduction {self.reduction!r}; known: none, pca, lda")
        if self.n_channels < 1 or self.n_classes < 2 or self.epochs < 1:
            raise ValueError("n_channels >= 1, n_classes >= 2 and epochs >= 1 are required")
        if not 0 < self.pca_variance <= 1:
            raise ValueError("pca_variance must be in (0, 1]")
        window_samples(self.rate_hz, self.window_s, self.step_s)
        make_vote(self.vote, self.vote_n)
        self.filter_spec()

    def filter_spec(self) -> FilterSpec:
        return FilterSpec(
            self.rate_hz,
            self.highpass_hz,
            self.lowpass_hz,
            self.mains_hz,
            self.notch_q,
            self.filter_order,
        )

    def feature_config(self) -> FeatureConfig:
        return FeatureConfig(
            FEATURE_SETS[self.feature_set],
            self.rate_hz,
            self.zc_threshold,
            self.ssc_threshold,
            self.wamp_threshold,
            self.ar_order,
        )

    @property
    def window(self) -> tuple[int, int]:
        """(length, step) in samples."""
        return window_samples(self.rate_hz, self.window_s, self.step_s)


@dataclass(frozen=True)
class Decision:
    """One decision of the streaming pipeline.

    Attributes:
        sample_index: stream index of the window's last sample + 1.
        raw: the classifier's class for this window.
        label: the class after the vote (what triggers).
        proba: (K,) class probabilities of the window.
        features: the window's raw feature row (label it and pass it to
            :meth:`EmgPipeline.partial_fit_features` to keep training).
    """

    sample_index: int
    raw: int
    label: int
    proba: np.ndarray
    features: np.ndarray

    @property
    def confidence(self) -> float:
        return float(self.proba[self.raw])


Recording = tuple[np.ndarray, np.ndarray]  # (samples (n, ch), labels (n,))


def load_training_modules(config: PipelineConfig) -> None:
    """Import now what training a pipeline of ``config`` will import (scikit-learn,
    ~0.5 s), so a live session that calibrates does not stall when calibration ends."""
    names = set(TRAINING_MODULES.get(config.classifier, ()))
    if config.reduction == "pca":
        names.add("sklearn.decomposition")
    elif config.reduction == "lda":
        names.add("sklearn.discriminant_analysis")
    for name in sorted(names):
        importlib.import_module(name)


class EmgPipeline:
    """Filter, window, featurise, reduce, classify and vote (see the module doc)."""

    def __init__(self, config: PipelineConfig | None = None) -> None:
        self.config = config or PipelineConfig()
        self.rng = np.random.default_rng(self.config.seed)
        self.classifier: Classifier | None = None
        self.scale_mean = np.zeros(0)
        self.scale_std = np.ones(0)
        self.proj_mean = np.zeros(0)
        self.proj_matrix = np.zeros((0, 0))
        self.reset_stream()

    # -- features -------------------------------------------------------------
    def window_features(self, windows: np.ndarray) -> np.ndarray:
        """Raw features (n_windows, F) of filtered windows (n_windows, N, channels)."""
        return extract(windows, self._features)

    def recording_features(
        self, samples: np.ndarray, labels: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter one recording and return (features, majority labels, pure flags)."""
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.config.n_channels:
            raise ValueError(f"expected (n, {self.config.n_channels}) samples, got shape {x.shape}")
        length, step = self.config.window
        filtered = filter_recording(x, self.config.filter_spec())
        feats = self.window_features(sliding_windows(filtered, length, step))
        if labels is None:
            return feats, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
        lab, pure = window_labels(np.asarray(labels), length, step)
        return feats, lab, pure

    def transform(self, features: np.ndarray) -> np.ndarray:
        """Scale (z-score by the training statistics) and reduce feature rows."""
        z = (np.atleast_2d(features) - self.scale_mean) / self.scale_std
        if self.config.reduction == "none":
            return z
        return (z - self.proj_mean) @ self.proj_matrix

    # -- training ---------------------------------------------------------------
    def _training_rows(self, recordings: Sequence[Recording]) -> tuple[np.ndarray, np.ndarray]:
        X, y = [], []
        for samples, labels in recordings:
            feats, lab, pure = self.recording_features(samples, labels)
            keep = pure if self.config.train_pure_only else np.ones(lab.size, dtype=bool)
            X.append(feats[keep])
            y.append(lab[keep])
        if not X or sum(len(v) for v in y) == 0:
            raise ValueError("no training windows (recordings shorter than one window?)")
        Xa, ya = np.concatenate(X), np.concatenate(y)
        if ya.max() >= self.config.n_classes:
            raise ValueError(f"labels must be in 0..{self.config.n_classes - 1}")
        return Xa, ya

    def fit(self, recordings: Sequence[Recording]) -> EmgPipeline:
        """Train everything on labelled recordings [(samples (n, ch), labels (n,)), ...]."""
        X, y = self._training_rows(recordings)
        return self.fit_features(X, y)

    def fit_features(self, X: np.ndarray, y: np.ndarray) -> EmgPipeline:
        """Train on raw feature rows (as from :meth:`recording_features`)."""
        self.rng = np.random.default_rng(self.config.seed)
        self.scale_mean = X.mean(axis=0)
        std = X.std(axis=0)
        self.scale_std = np.where(std > 1e-12, std, 1.0)
        z = (X - self.scale_mean) / self.scale_std
        if self.config.reduction == "pca":
            from sklearn.decomposition import PCA

            pca = PCA(n_components=self.config.pca_variance, svd_solver="full").fit(z)
            self.proj_mean, self.proj_matrix = pca.mean_, pca.components_.T
        elif self.config.reduction == "lda":
            from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

            lda = LinearDiscriminantAnalysis(solver="svd").fit(z, y)
            k = min(self.config.n_classes - 1, lda.scalings_.shape[1])
            self.proj_mean, self.proj_matrix = lda.xbar_, lda.scalings_[:, :k]
        self.classifier = make_classifier(
            self.config.classifier, self.config.n_classes, self.rng, self.config.epochs
        )
        self.classifier.fit(self.transform(X), y)
        self.reset_stream()
        return self

    def partial_fit_windows(self, windows: np.ndarray, labels: np.ndarray) -> None:
        """Online update with labelled, filtered windows (n, N, channels)."""
        self.partial_fit_features(self.window_features(windows), labels)

    def partial_fit_features(self, features: np.ndarray, labels: np.ndarray) -> None:
        """Online update of the classifier with raw feature rows; no refit."""
        if self.classifier is None:
            raise ValueError("fit the pipeline before updating it")
        self.classifier.partial_fit(self.transform(features), np.asarray(labels, dtype=np.int64))

    def partial_fit(self, recordings: Sequence[Recording]) -> None:
        X, y = self._training_rows(recordings)
        self.partial_fit_features(X, y)

    # -- decisions --------------------------------------------------------------
    def predict_proba_features(self, features: np.ndarray) -> np.ndarray:
        if self.classifier is None:
            raise ValueError("the pipeline is not trained")
        return self.classifier.predict_proba(self.transform(features))

    def predict_recording(self, samples: np.ndarray, voted: bool = True) -> np.ndarray:
        """Decisions for every window of one recording (offline, same as streaming)."""
        feats, _, _ = self.recording_features(samples)
        raw = self.predict_proba_features(feats).argmax(axis=1)
        if not voted:
            return raw
        vote = make_vote(self.config.vote, self.config.vote_n)
        return np.array([vote(int(c)) for c in raw], dtype=np.int64)

    def vote_latency_s(self) -> float:
        """Worst-case delay the vote adds to a clean change of class, s."""
        return make_vote(self.config.vote, self.config.vote_n).added_latency_s(
            self.config.window[1] / self.config.rate_hz
        )

    def reset_stream(self) -> None:
        """Start a new stream: filter state, window buffer and vote forgotten."""
        length, step = self.config.window
        self._length, self._step = length, step
        self._features = self.config.feature_config()
        self._width = self._features.width(self.config.n_channels)
        self._filter = EmgFilter(self.config.filter_spec(), self.config.n_channels)
        self._windows = StreamingWindows(length, step, self.config.n_channels)
        self._vote = make_vote(self.config.vote, self.config.vote_n)
        self._emitted = 0

    def stream_features(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Streaming without a classifier (e.g. the first calibration).

        Returns the raw feature rows (k, F) of the windows this batch of raw
        samples (n, channels) completed, and each window's end sample index (k,).
        The rows equal :meth:`recording_features` of the whole stream's windows
        to the last bit, whatever the batch sizes (the filter, windows and
        features compute the same operations in the same order).
        """
        windows = self._windows.push(self._filter.process(batch))
        k = windows.shape[0]
        first = self._emitted * self._step + self._length
        ends = np.arange(first, first + k * self._step, self._step)
        self._emitted += k
        if k == 0:
            return np.empty((0, self._width)), ends
        return extract(windows, self._features), ends

    def process(self, batch: np.ndarray) -> list[Decision]:
        """Streaming: raw samples (n, channels) in, decisions of completed windows out."""
        if self.classifier is None:
            raise ValueError("the pipeline is not trained")
        feats, ends = self.stream_features(batch)
        if feats.shape[0] == 0:
            return []
        proba = self.predict_proba_features(feats)
        raws = proba.argmax(axis=1).tolist()
        vote = self._vote
        return [
            Decision(end, raw, vote(raw), p, f)
            for p, f, end, raw in zip(proba, feats, ends.tolist(), raws, strict=True)
        ]

    # -- files --------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the trained pipeline as one ``.npz`` of plain arrays."""
        if self.classifier is None:
            raise ValueError("the pipeline is not trained")
        arrays = self.classifier.to_arrays()
        meta = {"format": FORMAT, "version": FORMAT_VERSION, "config": asdict(self.config)}
        path = Path(path)
        with path.open("wb") as fh:
            np.savez_compressed(
                fh,
                meta=np.array(json.dumps(meta)),
                scale_mean=self.scale_mean,
                scale_std=self.scale_std,
                proj_mean=self.proj_mean,
                proj_matrix=self.proj_matrix,
                rng_state=np.array(json.dumps(self.rng.bit_generator.state)),
                **{f"clf_{k}": v for k, v in arrays.items()},
            )

    @classmethod
    def load(cls, path: str | Path) -> EmgPipeline:
        """Read a pipeline written by :meth:`save`; :class:`PipelineFileError` if unusable."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != FORMAT:
                raise PipelineFileError(f"{path}: not an EMG pipeline file")
            if meta.get("version") != FORMAT_VERSION:
                raise PipelineFileError(
                    f"{path}: format version {meta.get('version')}, expected {FORMAT_VERSION}"
                )
            config = PipelineConfig(**meta["config"])
            pipe = cls(config)
            pipe.scale_mean = data["scale_mean"].astype(np.float64)
            pipe.scale_std = data["scale_std"].astype(np.float64)
            pipe.proj_mean = data["proj_mean"].astype(np.float64)
            pipe.proj_matrix = data["proj_matrix"].astype(np.float64)
            pipe.rng.bit_generator.state = json.loads(str(data["rng_state"]))
            clf_arrays = {k[4:]: v for k, v in data.items() if k.startswith("clf_")}
            pipe.classifier = classifier_from_arrays(
                config.classifier, config.n_classes, clf_arrays, pipe.rng
            )
            width = config.feature_config().width(config.n_channels)
            if pipe.scale_mean.shape != (width,) or not np.all(np.isfinite(pipe.scale_mean)):
                raise PipelineFileError(f"{path}: the scaler does not match the configuration")
        except PipelineFileError:
            raise
        except FileNotFoundError:
            raise PipelineFileError(f"{path}: no such model file") from None
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            text = " ".join(str(exc).split()) or type(exc).__name__
            raise PipelineFileError(f"{path}: corrupt EMG model ({text})") from None
        pipe.reset_stream()
        return pipe

"""Classifiers of feature vectors, one interface: fit / partial_fit / predict / predict_proba.

Classes are the integers 0..K−1 (the pipeline maps labels). ``partial_fit``
continues learning from new labelled rows without starting over: the online
forests and LP-Boost update their trees and weights; LDA, a batch method,
keeps its training rows and solves again with the new ones added.

Names (``--classifier``): see :data:`CLASSIFIERS`. Every one except ``rf``
saves to plain arrays (``to_arrays`` / :func:`classifier_from_arrays`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from adaptation.emg.forest import ForestParams, OnlineForest
from adaptation.emg.lpboost import LPBoostParams, OnlineLPBoost


class Classifier(Protocol):
    name: str
    n_classes: int

    def fit(self, X: np.ndarray, y: np.ndarray) -> None: ...
    def partial_fit(self, X: np.ndarray, y: np.ndarray) -> None: ...
    def predict_proba(self, X: np.ndarray) -> np.ndarray: ...
    def predict(self, X: np.ndarray) -> np.ndarray: ...
    def to_arrays(self) -> dict[str, np.ndarray]: ...


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


class LDAClassifier:
    """Linear discriminant analysis (scikit-learn, SVD solver): the baseline.

    Prediction uses the fitted linear discriminants ``X·coefᵀ + b`` with a
    softmax, which is scikit-learn's multi-class ``predict_proba``; keeping
    only those arrays makes the model saveable without pickle.
    """

    name = "lda"

    def __init__(self, n_classes: int, rng: np.random.Generator | None = None) -> None:
        self.n_classes = n_classes
        self.coef = np.zeros((n_classes, 0))
        self.intercept = np.zeros(n_classes)
        self._X = np.empty((0, 0))
        self._y = np.empty(0, dtype=np.int64)

    def fit(self, X: np.ndarray, y: np.ndarray) -> None:
        self._X = np.asarray(X, dtype=np.float64).copy()
        self._y = np.asarray(y, dtype=np.int64).copy()
        self._solve()

    def partial_fit(self, X: np.ndarray, y: np.ndarray) -> None:
        if self._X.size == 0:
            self.fit(X, y)
            return
        self._X = np.vstack([self._X, np.asarray(X, dtype=np.float64)])
        self._y = np.concatenate([self._y, np.asarray(y, dtype=np.int64)])
        self._solve()

    def _solve(self) -> None:
        from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

        present = np.unique(self._y)
        if present.size < 2:
            raise ValueError("LDA needs windows of at least two classes")
        lda = LinearDiscriminantAnalysis(solver="svd").fit(self._X, self._y)
        coef = np.atleast_2d(lda.coef_)
        intercept = np.atleast_1d(lda.intercept_)
        if present.size == 2:  # scikit-learn keeps one discriminant for two classes
            coef = np.vstack([-coef / 2, coef / 2])
            intercept = np.array([-intercept[0] / 2, intercept[0] / 2])
        # classes never seen get a score that never wins
        self.coef = np.zeros((self.n_classes, self._X.shape[1]))
        self.intercept = np.full(self.n_classes, -1e9)
        self.coef[present] = coef
        self.intercept[present] = intercept

    def decision(self, X: np.ndarray) -> np.ndarray:
        return np.atleast_2d(X) @ self.coef.T + self.intercept

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return _softmax(self.decision(X))

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.decision(X).argmax(axis=1)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"lda_coef": self.coef, "lda_intercept": self.intercept, "lda_X": self._X,
                "lda_y": self._y}  # fmt: skip

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.coef = arrays["lda_coef"].astype(np.float64)
        self.intercept = arrays["lda_intercept"].astype(np.float64)
        self._X = arrays["lda_X"].astype(np.float64)
        self._y = arrays["lda_y"].astype(np.int64)


class _OnlineBase:
    """Shared fit loop of the online learners: ``epochs`` shuffled passes."""

    name = ""
    n_classes = 0
    epochs = 1
    rng: np.random.Generator

    def _model(self, n_features: int) -> OnlineForest | OnlineLPBoost:
        raise NotImplementedError

    def fit(self, X: np.ndarray, y: np.ndarray) -> None:
        X = np.asarray(X, dtype=np.float64)
        y = np.asarray(y, dtype=np.int64)
        self.model = self._model(X.shape[1])
        for _ in range(self.epochs):
            order = self.rng.permutation(len(y))
            self.model.partial_fit(X[order], y[order])

    def partial_fit(self, X: np.ndarray, y: np.ndarray) -> None:
        X = np.asarray(X, dtype=np.float64)
        if getattr(self, "model", None) is None:
            self.model = self._model(X.shape[1])
        self.model.partial_fit(X, np.asarray(y, dtype=np.int64))

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.model.predict_proba(X)

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.predict_proba(X).argmax(axis=1)


class ForestClassifier(_OnlineBase):
    """A single online random forest (Saffari et al. 2009)."""

    name = "orf"

    def __init__(
        self,
        n_classes: int,
        rng: np.random.Generator,
        params: ForestParams | None = None,
        epochs: int = 1,
    ) -> None:
        self.n_classes = n_classes
        self.rng = rng
        self.params = params or ForestParams(n_trees=15)
        self.epochs = epochs
        self.model: OnlineForest | None = None  # type: ignore[assignment]

    def _model(self, n_features: int) -> OnlineForest:
        return OnlineForest(n_features, self.n_classes, self.params, self.rng)

    def to_arrays(self) -> dict[str, np.ndarray]:
        assert self.model is not None
        return self.model.to_arrays("orf_")

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.model = OnlineForest.from_arrays(arrays, "orf_", self.rng)


class LPBoostClassifier(_OnlineBase):
    """Online multi-class LP-Boost over small online forests (the source's method)."""

    name = "lpboost"

    def __init__(
        self,
        n_classes: int,
        rng: np.random.Generator,
        params: LPBoostParams | None = None,
        epochs: int = 1,
    ) -> None:
        self.n_classes = n_classes
        self.rng = rng
        self.params = params or LPBoostParams()
        self.epochs = epochs
        self.model: OnlineLPBoost | None = None  # type: ignore[assignment]

    def _model(self, n_features: int) -> OnlineLPBoost:
        return OnlineLPBoost(n_features, self.n_classes, self.params, self.rng)

    def to_arrays(self) -> dict[str, np.ndarray]:
        assert self.model is not None
        return self.model.to_arrays()

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.model = OnlineLPBoost.from_arrays(arrays, self.rng)


class LDALPBoostClassifier:
    """The mean of the LDA and LP-Boost class probabilities.

    The two err differently: LDA extrapolates linearly across the shift
    between sessions, the forests carve non-linear class borders.
    """

    name = "lda+lpboost"

    def __init__(self, n_classes: int, rng: np.random.Generator, epochs: int = 1) -> None:
        self.n_classes = n_classes
        self.lda = LDAClassifier(n_classes)
        self.boost = LPBoostClassifier(n_classes, rng, epochs=epochs)

    def fit(self, X: np.ndarray, y: np.ndarray) -> None:
        self.lda.fit(X, y)
        self.boost.fit(X, y)

    def partial_fit(self, X: np.ndarray, y: np.ndarray) -> None:
        self.lda.partial_fit(X, y)
        self.boost.partial_fit(X, y)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return 0.5 * (self.lda.predict_proba(X) + self.boost.predict_proba(X))

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.predict_proba(X).argmax(axis=1)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {**self.lda.to_arrays(), **self.boost.to_arrays()}

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.lda.load_arrays(arrays)
        self.boost.load_arrays(arrays)


class SklearnForestClassifier:
    """scikit-learn's (batch) random forest: a comparison only, not saveable."""

    name = "rf"

    def __init__(self, n_classes: int, rng: np.random.Generator, n_trees: int = 100) -> None:
        self.n_classes = n_classes
        self.seed = int(rng.integers(2**31 - 1))
        self.n_trees = n_trees
        self._X = np.empty((0, 0))
        self._y = np.empty(0, dtype=np.int64)

    def fit(self, X: np.ndarray, y: np.ndarray) -> None:
        from sklearn.ensemble import RandomForestClassifier

        self._X, self._y = np.asarray(X, dtype=np.float64), np.asarray(y, dtype=np.int64)
        self.model = RandomForestClassifier(self.n_trees, random_state=self.seed, n_jobs=1)
        self.model.fit(self._X, self._y)

    def partial_fit(self, X: np.ndarray, y: np.ndarray) -> None:
        if self._X.size == 0:
            self.fit(X, y)
        else:
            self.fit(np.vstack([self._X, X]), np.concatenate([self._y, y]))

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        out = np.zeros((np.atleast_2d(X).shape[0], self.n_classes))
        out[:, self.model.classes_] = self.model.predict_proba(np.atleast_2d(X))
        return out

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.predict_proba(X).argmax(axis=1)

    def to_arrays(self) -> dict[str, np.ndarray]:
        raise ValueError("the 'rf' classifier is a comparison only and cannot be saved")


#: ``--classifier`` names.
CLASSIFIERS = ("lda", "lpboost", "orf", "lda+lpboost", "rf")


def make_classifier(
    name: str, n_classes: int, rng: np.random.Generator, epochs: int = 1
) -> Classifier:
    """A new, untrained classifier by name (see :data:`CLASSIFIERS`)."""
    if name == "lda":
        return LDAClassifier(n_classes)
    if name == "lpboost":
        return LPBoostClassifier(n_classes, rng, epochs=epochs)
    if name == "orf":
        return ForestClassifier(n_classes, rng, epochs=epochs)
    if name == "lda+lpboost":
        return LDALPBoostClassifier(n_classes, rng, epochs=epochs)
    if name == "rf":
        return SklearnForestClassifier(n_classes, rng)
    raise ValueError(f"unknown classifier {name!r}; known: {', '.join(CLASSIFIERS)}")


#: the scikit-learn modules training a classifier imports (lazily: most sessions never train)
TRAINING_MODULES: dict[str, tuple[str, ...]] = {
    "lda": ("sklearn.discriminant_analysis",),
    "lda+lpboost": ("sklearn.discriminant_analysis",),
    "rf": ("sklearn.ensemble",),
}


def classifier_from_arrays(
    name: str, n_classes: int, arrays: dict[str, np.ndarray], rng: np.random.Generator
) -> Classifier:
    clf = make_classifier(name, n_classes, rng)
    if isinstance(clf, SklearnForestClassifier):
        raise ValueError("the 'rf' classifier cannot be loaded")
    clf.load_arrays(arrays)  # type: ignore[union-attr]
    return clf

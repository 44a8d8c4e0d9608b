"""The paper's SVR edge model: training data, deterministic training, kernel comparison, JSON export.

Training data (as in the paper: 3x3 binary frames cut from one labelled binary image):
the synthetic reference tile (1024 x 1024 px, its own seed) is converted to gray and Otsu-
binarised; every window is labelled by the reference segmentation below; ``n_train`` windows
are drawn from the left half of the image and ``n_test`` from the right half, half of each
set edges, half non-edges, without replacement, from the generator ``svr.training``.

Reference segmentation (the labels): a window is an edge when its centre pixel is 1 and at
least one of its four direct neighbours is 0, i.e. the centre lies on the inner boundary of the
binary image (``binary - erode(binary)`` with a cross-shaped element).

Labels are 0 / 1 (regression targets, as the paper's Y). The decision is
``f(x) = sum_j a_j exp(-gamma ||x - sv_j||^2) + b - 0.5``: edge when ``f(x) >= 0``, so the
hardware's sign test on ``acc + bias`` applies with ``bias = b - 0.5``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.errors import HarnessError
from harness.geo.synthetic import SyntheticTileSpec, render_synthetic_pair
from harness.resources import DATA_DIR
from harness.rng import generator
from harness.vision.preprocess import binarise, to_gray
from harness.vision.windows import all_patterns, pattern_index, windows_of

if TYPE_CHECKING:  # scikit-learn is imported only to train (it adds about a second to every start)
    from sklearn.svm import SVR

__all__ = [
    "TrainingConfig",
    "Dataset",
    "SvrModel",
    "KernelResult",
    "label_windows",
    "build_dataset",
    "train_kernels",
    "DEFAULT_MODEL_PATH",
    "load_model",
    "model_metrics",
    "kernel_table_rows",
    "training_summary",
]

DEFAULT_MODEL_PATH = DATA_DIR / "svr_model.json"
DECISION_THRESHOLD = 0.5  # labels are 0/1; an edge is a prediction >= 0.5
_FORMAT = "harness.svr/1"

# Deterministic grid search per kernel (5-fold CV with a fixed shuffle, scored by MSE).
PARAM_GRIDS: dict[str, dict[str, list[Any]]] = {
    "rbf": {
        "C": [0.3, 1.0, 3.0, 10.0, 30.0],
        "gamma": [0.05, 0.1, 0.2, 0.4, 0.8],
        "epsilon": [0.01, 0.05, 0.1],
    },
    "poly": {
        "C": [0.1, 1.0, 10.0],
        "gamma": [0.1, 0.3, 1.0],
        "degree": [2, 3],
        "coef0": [0.0, 1.0],
        "epsilon": [0.05],
    },
    "linear": {"C": [0.01, 0.1, 1.0, 10.0], "epsilon": [0.01, 0.05, 0.1]},
}


@dataclass(frozen=True)
class TrainingConfig:
    """How the training and test windows are drawn."""

    n_train: int = 208
    n_test: int = 88
    seed: int = 2024
    image_px: int = 1024
    gsd_m: float = 0.5
    center_deg: tuple[float, float] = (-23.2, -45.9)


@dataclass(frozen=True)
class Dataset:
    """Binary windows (N, 9) uint8 and 0/1 labels (N,), split into independent train and test sets."""

    x_train: np.ndarray
    y_train: np.ndarray
    x_test: np.ndarray
    y_test: np.ndarray

    def sha256(self) -> str:
        """Hash of the training and test arrays (identifies the training set in the model JSON)."""
        h = hashlib.sha256()
        for a in (self.x_train, self.y_train, self.x_test, self.y_test):
            h.update(np.ascontiguousarray(a, dtype=np.uint8).tobytes())
        return h.hexdigest()


def label_windows(windows: np.ndarray) -> np.ndarray:
    """Reference labels (N,) uint8: 1 when the centre is 1 and one of its 4 neighbours is 0."""
    centre = windows[:, 4] == 1
    open_side = (windows[:, [1, 3, 5, 7]] == 0).any(axis=1)
    return (centre & open_side).astype(np.uint8)


def _training_binary(config: TrainingConfig) -> np.ndarray:
    spec = SyntheticTileSpec(
        math.radians(config.center_deg[0]),
        math.radians(config.center_deg[1]),
        config.gsd_m,
        (config.image_px, config.image_px),
        config.seed,
    )
    reference, _ = render_synthetic_pair(spec)
    return binarise(to_gray(reference))


def _draw(windows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    labels = label_windows(windows)
    n_edge = n // 2
    picks = []
    for value, count in ((1, n_edge), (0, n - n_edge)):
        pool = np.flatnonzero(labels == value)
        if len(pool) < count:
            raise HarnessError(f"the training image has only {len(pool)} windows labelled {value}, need {count}")
        picks.append(rng.choice(pool, size=count, replace=False))
    order = np.concatenate(picks)
    order = order[rng.permutation(len(order))]
    return windows[order], labels[order]


def build_dataset(config: TrainingConfig) -> Dataset:
    """Cut the training windows from the left half and the test windows from the right half."""
    binary = _training_binary(config)
    half = binary.shape[1] // 2
    rng = generator(config.seed, "svr.training")
    x_train, y_train = _draw(windows_of(binary[:, :half]), config.n_train, rng)
    x_test, y_test = _draw(windows_of(binary[:, half:]), config.n_test, rng)
    return Dataset(x_train, y_train, x_test, y_test)


@dataclass(frozen=True)
class SvrModel:
    """An exported RBF SVR: everything the float, fixed-point and RTL detectors need.

    ``decision(x) = sum_j dual_coef[j] * exp(-gamma * ||x - support_vectors[j]||^2) + bias``;
    edge when ``decision >= 0``. ``bias`` already includes ``- threshold``. ``sigma`` gives the
    same kernel as the paper's nine per-dimension sigmas: ``gamma = 1 / (2 sigma_i^2)``.
    """

    support_vectors: np.ndarray  # (n_sv, 9) uint8, binary
    dual_coef: np.ndarray  # (n_sv,) float64, alpha_j - alpha_j*
    intercept: float  # scikit-learn's intercept_ (b)
    threshold: float  # 0.5: labels are 0/1
    gamma: float
    hyper_parameters: dict[str, float]
    training_set_sha256: str
    metrics: dict[str, float] = field(default_factory=dict)

    @property
    def bias(self) -> float:
        """Constant added before the sign test: intercept - threshold."""
        return self.intercept - self.threshold

    @property
    def sigma(self) -> list[float]:
        """Per-dimension kernel widths (all equal here), as the paper reports them."""
        return [1.0 / math.sqrt(2.0 * self.gamma)] * self.support_vectors.shape[1]

    def decision(self, windows: np.ndarray) -> np.ndarray:
        """Decision values (N,) of binary windows (N, 9); float64."""
        d2 = ((windows[:, None, :].astype(np.float64) - self.support_vectors[None, :, :]) ** 2).sum(axis=2)
        return np.asarray(np.exp(-self.gamma * d2) @ self.dual_coef + self.bias)

    def classify(self, windows: np.ndarray) -> np.ndarray:
        """Edge (1) / non-edge (0) per window (N,) uint8."""
        return (self.decision(windows) >= 0.0).astype(np.uint8)

    def model_hash(self) -> str:
        """12 hex digits identifying the exported parameters (used by generated HDL and caches)."""
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:12]

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict; floats are written with full precision."""
        return {
            "format": _FORMAT,
            "kernel": "rbf",
            "support_vectors": self.support_vectors.astype(int).tolist(),
            "dual_coef": [float(v) for v in self.dual_coef],
            "intercept": float(self.intercept),
            "threshold": float(self.threshold),
            "bias": float(self.bias),
            "gamma": float(self.gamma),
            "sigma": self.sigma,
            "n_support_vectors": int(len(self.dual_coef)),
            "hyper_parameters": self.hyper_parameters,
            "training_set_sha256": self.training_set_sha256,
            "metrics": self.metrics,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SvrModel:
        """Inverse of :meth:`to_json`."""
        if data.get("format") != _FORMAT:
            raise HarnessError(f"unknown SVR model format {data.get('format')!r}; expected {_FORMAT!r}")
        return cls(
            support_vectors=np.array(data["support_vectors"], dtype=np.uint8),
            dual_coef=np.array(data["dual_coef"], dtype=np.float64),
            intercept=float(data["intercept"]),
            threshold=float(data["threshold"]),
            gamma=float(data["gamma"]),
            hyper_parameters=dict(data["hyper_parameters"]),
            training_set_sha256=str(data["training_set_sha256"]),
            metrics=dict(data.get("metrics", {})),
        )

    @classmethod
    def from_sklearn(cls, fitted: SVR, dataset: Dataset, metrics: dict[str, float]) -> SvrModel:
        """Export a fitted RBF SVR and check it reproduces ``predict`` on all 512 binary windows."""
        if not np.all(np.isin(fitted.support_vectors_, (0.0, 1.0))):
            raise ValueError("support vectors must be binary windows")
        gamma = float(fitted._gamma)
        model = cls(
            support_vectors=fitted.support_vectors_.astype(np.uint8),
            dual_coef=fitted.dual_coef_.ravel().astype(np.float64),
            intercept=float(fitted.intercept_[0]),
            threshold=DECISION_THRESHOLD,
            gamma=gamma,
            hyper_parameters={k: float(v) for k, v in fitted.get_params().items() if k in ("C", "epsilon", "gamma")},
            training_set_sha256=dataset.sha256(),
            metrics=metrics,
        )
        patterns = all_patterns()
        reference = fitted.predict(patterns.astype(np.float64)) - DECISION_THRESHOLD
        worst = float(np.max(np.abs(model.decision(patterns) - reference)))
        if worst > 1e-9:
            raise AssertionError(f"exported model differs from scikit-learn by {worst:.3g} on the 512 windows")
        return model


@dataclass(frozen=True)
class KernelResult:
    """One kernel of the comparison: chosen hyper-parameters and test figures."""

    kernel: str
    best_params: dict[str, float]
    cv_mse: float
    test_mse: float  # on the drawn test windows (many repeat a training pattern: see n_test_seen)
    test_accuracy: float
    all_patterns_accuracy: float  # against the reference segmentation on all 512 windows
    n_support_vectors: int
    unseen_mse: float = math.nan  # on the patterns absent from the training set (disjoint by construction)
    unseen_accuracy: float = math.nan
    all_patterns_mse: float = math.nan
    n_unseen: int = 0  # of the 512 patterns, how many the training set does not contain
    n_test_seen: int = 0  # drawn test windows whose pattern is also in the training set


def train_kernels(dataset: Dataset, seed: int) -> tuple[list[KernelResult], SVR]:
    """Grid-search each kernel, score it on the test set, return the results and the fitted RBF model."""
    from sklearn.model_selection import GridSearchCV, KFold
    from sklearn.svm import SVR

    results = []
    fitted_rbf: SVR | None = None
    patterns = all_patterns()
    truth = label_windows(patterns)
    trained = np.zeros(len(patterns), dtype=bool)
    trained[pattern_index(dataset.x_train)] = True
    unseen = ~trained  # pattern i is window i (harness.vision.windows.all_patterns)
    n_test_seen = int(trained[pattern_index(dataset.x_test)].sum())
    for kernel, grid in PARAM_GRIDS.items():
        search = GridSearchCV(
            SVR(kernel=kernel),
            grid,
            scoring="neg_mean_squared_error",
            cv=KFold(n_splits=5, shuffle=True, random_state=seed),
            n_jobs=1,
        )
        search.fit(dataset.x_train.astype(np.float64), dataset.y_train.astype(np.float64))
        best: SVR = search.best_estimator_
        pred = best.predict(dataset.x_test.astype(np.float64))
        on_all = best.predict(patterns.astype(np.float64))
        on_patterns = on_all >= DECISION_THRESHOLD
        results.append(
            KernelResult(
                kernel=kernel,
                best_params={k: float(v) for k, v in search.best_params_.items()},
                cv_mse=float(-search.best_score_),
                test_mse=float(np.mean((pred - dataset.y_test) ** 2)),
                test_accuracy=float(np.mean((pred >= DECISION_THRESHOLD) == dataset.y_test.astype(bool))),
                all_patterns_accuracy=float(np.mean(on_patterns == truth.astype(bool))),
                n_support_vectors=int(len(best.support_)),
                unseen_mse=float(np.mean((on_all[unseen] - truth[unseen]) ** 2)),
                unseen_accuracy=float(np.mean(on_patterns[unseen] == truth[unseen].astype(bool))),
                all_patterns_mse=float(np.mean((on_all - truth) ** 2)),
                n_unseen=int(unseen.sum()),
                n_test_seen=n_test_seen,
            )
        )
        if kernel == "rbf":
            fitted_rbf = best
    assert fitted_rbf is not None
    return results, fitted_rbf


def load_model(path: Path = DEFAULT_MODEL_PATH) -> SvrModel:
    """Read an exported model JSON (``harness train`` writes the default one)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise HarnessError(f"{path}: SVR model not found; run 'harness train' to create it") from None
    except json.JSONDecodeError as exc:
        raise HarnessError(f"{path}: not valid JSON: {exc}") from None
    return SvrModel.from_json(data)


def model_metrics(result: KernelResult) -> dict[str, float]:
    """The figures of the exported kernel that travel inside the model JSON."""
    return {
        "test_mse": result.test_mse,
        "test_accuracy": result.test_accuracy,
        "all_patterns_accuracy": result.all_patterns_accuracy,
        "cv_mse": result.cv_mse,
    }


def kernel_table_rows(results: list[KernelResult]) -> list[tuple[str, ...]]:
    """Rows of the kernel-comparison table: the unseen patterns first, all 512, the drawn test set,
    the paper's MSE."""
    paper = {"rbf": "0.0146", "poly": "0.0586", "linear": "0.2801"}
    return [
        (
            r.kernel,
            f"{r.unseen_mse:.4f}",
            f"{100 * r.unseen_accuracy:.1f}",
            f"{r.all_patterns_mse:.4f}",
            f"{100 * r.all_patterns_accuracy:.1f}",
            f"{r.test_mse:.4f}",
            f"{100 * r.test_accuracy:.1f}",
            paper[r.kernel],
            str(r.n_support_vectors),
            ", ".join(f"{k}={v:g}" for k, v in sorted(r.best_params.items())),
        )
        for r in results
    ]


def training_summary(config: TrainingConfig) -> dict[str, Any]:
    """The training configuration as written beside the model."""
    import sklearn

    return asdict(config) | {"sklearn": sklearn.__version__}

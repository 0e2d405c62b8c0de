"""The chapter II model selection: a halving grid search over docs/thesis.md §5's grid, 5-fold CV
on the train split, and the over-fit rule on the holdout split.

Over-fit rule (thesis 2.2.2): the search's winner is refitted on the train split; if its train
RMSE is at least `overfit_ratio` (10) times smaller than its RMSE on the holdout split, that
candidate is removed from the grid and the whole search runs again, until a winner passes.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from sklearn.experimental import enable_halving_search_cv  # noqa: F401  (registers the class)
from sklearn.metrics import make_scorer
from sklearn.model_selection import HalvingGridSearchCV, KFold

from stereo_lightning.evaluation.metrics import euclidean_rmse
from stereo_lightning.svr.bank import HogSetting
from stereo_lightning.svr.hog import COLOURS, GRAY, RGB
from stereo_lightning.svr.pipeline import (
    KERNELS,
    LINEAR_FAMILY,
    SVR_FAMILY,
    build_search_pipeline,
    from_search_params,
    to_search_params,
)

CV_FOLDS = 5
# The docs/thesis.md §6 metric; scikit-learn maximises scores, so the search ranks by negative RMSE.
rmse_scorer = make_scorer(euclidean_rmse, greater_is_better=False)


class SearchError(RuntimeError):
    """The search could not produce a winner (e.g. every candidate over-fits)."""


@dataclass(frozen=True)
class Grid:
    """docs/thesis.md §5's grid (972 candidates). A `pca` of None adds the thesis's "HOG only"
    models (no PCA). The search fits those through the bank's Gram matrix as cheaply as the others
    (`BankedHogPca(compact=True)`); only the retrained winner sees the raw features (up to
    271,674 of them at 640×360). They are off by default, as docs/thesis.md §5's grid has no such
    value; `--pca none,0.5,0.7,0.9` adds them."""

    colours: tuple[str, ...] = (GRAY, RGB)
    pca: tuple[float | None, ...] = (0.5, 0.7, 0.9)
    C: tuple[float, ...] = (0.01, 1.0, 10.0, 30.0)
    kernels: tuple[str, ...] = KERNELS
    cell_sizes: tuple[int, ...] = (8, 16)
    bins: tuple[int, ...] = (4, 5, 9)
    blocks: tuple[int, ...] = (1, 2, 3)
    families: tuple[str, ...] = (SVR_FAMILY, LINEAR_FAMILY)

    def __post_init__(self):
        for name, allowed in (("colours", COLOURS), ("kernels", KERNELS)):
            bad = [v for v in getattr(self, name) if v not in allowed]
            if bad:
                raise ValueError(f"{name}: unknown value(s) {bad}; choose from {allowed}")
        bad_families = [f for f in self.families if f not in (SVR_FAMILY, LINEAR_FAMILY)]
        if bad_families:
            raise ValueError(f"families: unknown value(s) {bad_families}")
        if any(v is not None and not 0 < v < 1 for v in self.pca):
            raise ValueError(f"pca: fractions of variance must lie in (0, 1), got {self.pca}")
        if any(c <= 0 for c in self.C):
            raise ValueError(f"C must be positive, got {self.C}")
        for name in ("cell_sizes", "bins", "blocks"):
            if any(int(v) != v or v < 1 for v in getattr(self, name)):
                raise ValueError(f"{name} must be positive integers, got {getattr(self, name)}")
        for name in ("colours", "pca", "cell_sizes", "bins", "blocks", "families"):
            if not getattr(self, name):
                raise ValueError(f"{name}: the grid needs at least one value")
        if SVR_FAMILY in self.families and not (self.C and self.kernels):
            raise ValueError("the SVR family needs at least one C and one kernel")

    def hog_settings(self) -> list[HogSetting]:
        return [
            HogSetting(*values)
            for values in itertools.product(self.colours, self.cell_sizes, self.bins, self.blocks)
        ]

    def candidates(self) -> list[dict]:
        """Every candidate as plain pipeline parameters (linear regression has no C/kernel)."""
        models = []
        if SVR_FAMILY in self.families:
            models += [
                {"model__family": SVR_FAMILY, "model__kernel": k, "model__C": float(c)}
                for k, c in itertools.product(self.kernels, self.C)
            ]
        if LINEAR_FAMILY in self.families:
            models.append({"model__family": LINEAR_FAMILY})
        out = []
        for setting, variance, model in itertools.product(self.hog_settings(), self.pca, models):
            out.append(
                {
                    "hog__colour": setting.colour,
                    "hog__cell_size": int(setting.cell_size),
                    "hog__bins": int(setting.bins),
                    "hog__cells_per_block": int(setting.cells_per_block),
                    "reduce__variance": variance,
                    **model,
                }
            )
        return out

    def as_dict(self) -> dict:
        return asdict(self)


def describe(params: dict) -> str:
    """A one-line name, in the spirit of the thesis's table 3."""
    if params["model__family"] == SVR_FAMILY:
        model = f"SVR {params['model__kernel']} C={params['model__C']:g}"
    else:
        model = "linear regression"
    variance = params["reduce__variance"]
    pca = "no PCA" if variance is None else f"PCA {variance:g}"
    cell = params["hog__cell_size"]
    block = params["hog__cells_per_block"]
    return (
        f"{model}, {pca}, {params['hog__colour']}, cell {cell}x{cell}, "
        f"block {block}x{block}, {params['hog__bins']} bins"
    )


def halving_min_resources(n_samples: int, n_candidates: int, factor: int) -> int:
    """The first round's sample count, chosen so that the last round uses (almost) all samples.
    Scikit-learn's 'exhaust' does so only when candidates, not samples, limit the rounds."""
    smallest = 2 * CV_FOLDS  # scikit-learn's floor for regressors
    if n_samples < smallest:
        raise SearchError(f"{n_samples} training samples: {CV_FOLDS}-fold CV needs {smallest}")
    possible = 1 + math.floor(math.log(n_samples / smallest, factor))
    required = 1 + math.floor(math.log(max(n_candidates, 1), factor))
    rounds = max(1, min(possible, required))
    return max(smallest, n_samples // factor ** (rounds - 1))


class _HalvingGridSearch(HalvingGridSearchCV):
    """HalvingGridSearchCV without scikit-learn 1.9's per-fit callback contexts.

    Each fit's context links to its parent, which lists every sibling, so pickling one fit
    for a worker process pickles the contexts of all the round's fits: the first round of the
    full grid (4,860 fits) spent most of its time pickling. No callbacks are used here, and
    scikit-learn's own fit runs without a context when given none; the search is otherwise
    the stock one (a test compares their results)."""

    def _run_search(self, evaluate_candidates, *, callback_ctx=None):
        def evaluate_without_contexts(candidate_params, cv=None, more_results=None, **_):
            return evaluate_candidates(candidate_params, cv=cv, more_results=more_results)

        super()._run_search(evaluate_without_contexts, callback_ctx=callback_ctx)


@dataclass(frozen=True)
class SearchSettings:
    """How the model is selected, once for the CLI, the run and the search: the CV and halving
    seed, worker processes, the over-fit rule (a winner whose holdout RMSE is at least
    ``overfit_ratio`` times its train RMSE is removed and the search runs again, at most
    ``max_searches`` times), the halving factor and how many runners-up the report keeps."""

    seed: int = 0
    n_jobs: int = 2
    overfit_ratio: float = 10.0
    max_searches: int = 20
    factor: int = 3
    top_k: int = 5

    def __post_init__(self):
        if self.overfit_ratio <= 1 or self.max_searches < 1 or self.factor < 2:
            raise ValueError("--overfit-ratio must be > 1, --max-searches >= 1, --factor >= 2")
        if self.n_jobs < 1:
            raise ValueError("--jobs must be at least 1")


def run_halving_search(
    candidates: list[dict],
    bank_dir: str,
    labels: np.ndarray,
    settings: SearchSettings,
) -> HalvingGridSearchCV:
    """One halving grid search over the bank rows 0..len(labels)-1 (the train split)."""
    if not candidates:
        raise SearchError("no candidate left in the grid")
    rows = np.arange(len(labels)).reshape(-1, 1)
    search = _HalvingGridSearch(
        build_search_pipeline({}, bank_dir),
        [{name: [value] for name, value in to_search_params(c).items()} for c in candidates],
        factor=settings.factor,
        min_resources=halving_min_resources(len(labels), len(candidates), settings.factor),
        cv=KFold(CV_FOLDS, shuffle=True, random_state=settings.seed),
        scoring=rmse_scorer,
        refit=False,
        error_score="raise",
        return_train_score=True,
        random_state=settings.seed,
        n_jobs=settings.n_jobs,
    )
    search.fit(rows, labels)
    return search


def ranked_candidates(search: HalvingGridSearchCV) -> list[dict]:
    """Candidates of the search, best first: those that reached the last round ranked by CV
    RMSE, then those eliminated one round earlier, and so on."""
    results = search.cv_results_
    latest: dict[str, int] = {}
    for index, params in enumerate(results["params"]):
        key = repr(sorted(params.items()))
        if key not in latest or results["iter"][index] > results["iter"][latest[key]]:
            latest[key] = index
    order = sorted(
        latest.values(), key=lambda i: (-results["iter"][i], -results["mean_test_score"][i])
    )
    ranked = []
    for i in order:
        params = from_search_params(results["params"][i])
        ranked.append(
            {
                "params": params,
                "name": describe(params),
                "round": int(results["iter"][i]),
                "samples": int(results["n_resources"][i]),
                "cv_validation_rmse": float(-results["mean_test_score"][i]),
                "cv_train_rmse": float(-results["mean_train_score"][i]),
            }
        )
    return ranked


def train_and_holdout_rmse(
    params: dict, bank_dir: str, train_labels: np.ndarray, holdout_labels: np.ndarray
) -> tuple[float, float]:
    """Fit on the train rows of the bank; RMSE on them and on the holdout rows after them."""
    n_train = len(train_labels)
    train_rows = np.arange(n_train).reshape(-1, 1)
    holdout_rows = np.arange(n_train, n_train + len(holdout_labels)).reshape(-1, 1)
    model = build_search_pipeline(params, bank_dir).fit(train_rows, train_labels)
    return (
        euclidean_rmse(model.predict(train_rows), train_labels),
        euclidean_rmse(model.predict(holdout_rows), holdout_labels),
    )


@dataclass
class SelectionResult:
    winner: dict
    winner_train_rmse: float
    winner_holdout_rmse: float
    top: list[dict]  # the best candidates of the last search, with train/holdout RMSE
    removed: list[dict] = field(default_factory=list)  # over-fitters, in order of removal
    rounds: list[dict] = field(default_factory=list)  # one entry per search run
    seconds: float = 0.0


def select_model(
    grid_candidates: list[dict],
    bank_dir: str,
    train_labels: np.ndarray,
    holdout_labels: np.ndarray,
    settings: SearchSettings = SearchSettings(),
    log=print,
) -> SelectionResult:
    """Search, apply the over-fit rule, repeat without each over-fitting winner."""
    started = time.perf_counter()
    candidates = list(grid_candidates)
    removed: list[dict] = []
    rounds: list[dict] = []
    for attempt in range(1, settings.max_searches + 1):
        t0 = time.perf_counter()
        search = run_halving_search(candidates, bank_dir, train_labels, settings)
        ranked = ranked_candidates(search)
        best = ranked[0]
        train_rmse, holdout_rmse = train_and_holdout_rmse(
            best["params"], bank_dir, train_labels, holdout_labels
        )
        overfits = train_rmse * settings.overfit_ratio <= holdout_rmse
        rounds.append(
            {
                "search": attempt,
                "candidates": len(candidates),
                "seconds": time.perf_counter() - t0,
                "winner": best["name"],
                "train_rmse": train_rmse,
                "holdout_rmse": holdout_rmse,
                "overfits": overfits,
            }
        )
        log(
            f"search {attempt}: {len(candidates)} candidates, winner {best['name']}: "
            f"train {train_rmse:.4f} m, holdout {holdout_rmse:.4f} m"
            + (" -> over-fits, removed" if overfits else "")
        )
        if not overfits:
            top = []
            for entry in ranked[: settings.top_k]:
                train, holdout = (
                    (train_rmse, holdout_rmse)
                    if entry is best
                    else train_and_holdout_rmse(
                        entry["params"], bank_dir, train_labels, holdout_labels
                    )
                )
                top.append({**entry, "train_rmse": train, "holdout_rmse": holdout})
            return SelectionResult(
                winner=best["params"],
                winner_train_rmse=train_rmse,
                winner_holdout_rmse=holdout_rmse,
                top=top,
                removed=removed,
                rounds=rounds,
                seconds=time.perf_counter() - started,
            )
        removed.append({**best, "train_rmse": train_rmse, "holdout_rmse": holdout_rmse})
        candidates = [c for c in candidates if c != best["params"]]
    raise SearchError(
        f"{settings.max_searches} searches in a row chose an over-fitting winner; "
        "raise --max-searches or narrow the grid"
    )

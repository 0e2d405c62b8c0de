"""How much one 23-position test split can say: a fixed SVR refitted over many redrawn splits.

The thesis reports its SVR on one random tenth of its 229 sphere positions, under a seed it
does not give. A test of 23 positions is small enough that which 23 they are moves the RMSE
by tens of centimetres, so one split's figure against the thesis's is a comparison of two
draws. ``split_draws`` pools a set's train, holdout and test rows, draws ``draws`` new test
splits of the same size (the rest trains, as the winner is retrained on all non-test data),
refits one candidate's pipeline on each and scores each test split under every reading of the
RMSE (docs/thesis.md §6). The hyper-parameters stay fixed: the question is the split's, not
the search's. HOG is computed once for all rows (it is per image); PCA and the regressor are
fitted per draw on that draw's training rows only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_lightning.evaluation.metrics import position_metrics
from stereo_lightning.svr.data import Split
from stereo_lightning.svr.pipeline import build_pipeline

READINGS = ("rmse_m", "rmse_pooled_m", "rmse_axis_mean_m")
DRAW_SEED = 20221101  # fixed once, so every rerun redraws the same splits


@dataclass(frozen=True)
class SplitDraws:
    """Each draw's test metrics under READINGS (draws, 3), and the test size drawn."""

    readings: np.ndarray
    test_size: int

    def quantile(self, reading: str, q: float) -> float:
        return float(np.quantile(self.readings[:, READINGS.index(reading)], q))

    def share_within(self, reading: str, bound_m: float) -> float:
        """The fraction of draws whose ``reading`` is at most ``bound_m``."""
        return float(np.mean(self.readings[:, READINGS.index(reading)] <= bound_m))


def split_draws(splits: list[Split], params: dict, test_size: int, draws: int) -> SplitDraws:
    """``draws`` redrawn test splits of ``test_size`` rows from all of ``splits``' rows, the
    pipeline of ``params`` refitted on the rest of each."""
    images = np.concatenate([s.images for s in splits])
    labels = np.concatenate([s.labels for s in splits])
    if not 0 < test_size < len(labels):
        raise ValueError(f"a test split of {test_size} rows from {len(labels)}")
    if draws < 1:
        raise ValueError(f"{draws} draws: at least one is needed")
    features = build_pipeline(params)[0].transform(images)
    generator = np.random.default_rng(DRAW_SEED)
    readings = []
    for _ in range(draws):
        order = generator.permutation(len(labels))
        test, rest = order[:test_size], order[test_size:]
        fitted = build_pipeline(params)[1:].fit(features[rest], labels[rest])
        metrics = position_metrics(fitted.predict(features[test]), labels[test])
        readings.append([metrics[r] for r in READINGS])
    return SplitDraws(np.asarray(readings), test_size)

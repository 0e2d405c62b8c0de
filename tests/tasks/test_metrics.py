"""The training metrics (docs/thesis.md §6, torchmetrics) against their definitions and the
numpy ones of evaluation.metrics, accumulated over uneven batches."""

import numpy as np
import pytest
import torch
from sklearn.metrics import r2_score

from stereo_lightning.tasks.metrics import position_metric_collection


@pytest.fixture
def predictions():
    rng = np.random.default_rng(0)
    true = rng.uniform([12, -8, -5], [20, 8, 5], size=(41, 3))
    predicted = true + rng.normal(0, [0.3, 0.1, 0.05], size=true.shape)
    return predicted, true


def test_metrics_match_their_definitions_over_batches_including_one_of_one(predictions):
    predicted, true = predictions
    metrics = position_metric_collection("val_")
    for batch in np.split(np.arange(len(true)), [1, 17, 40]):  # sizes 1, 16, 23, 1
        metrics.update(torch.tensor(predicted[batch]).float(), torch.tensor(true[batch]).float())
    values = {key: float(value) for key, value in metrics.compute().items()}
    error = predicted - true
    distance = np.linalg.norm(error, axis=1)
    assert set(values) == {
        "val_rmse", "val_rmse_x", "val_rmse_y", "val_rmse_z", "val_mae", "val_r2", "val_p95"
    }  # fmt: skip
    assert values["val_rmse"] == pytest.approx(np.sqrt(np.mean(distance**2)), rel=1e-5)
    for axis, name in enumerate("xyz"):
        expected = np.sqrt(np.mean(error[:, axis] ** 2))
        assert values[f"val_rmse_{name}"] == pytest.approx(expected, rel=1e-5)
    assert values["val_mae"] == pytest.approx(np.mean(np.abs(error)), rel=1e-5)
    assert values["val_r2"] == pytest.approx(r2_score(true, predicted), rel=1e-4)
    assert values["val_p95"] == pytest.approx(np.quantile(distance, 0.95), rel=1e-5)


def test_rmse_is_the_euclidean_one_not_the_mean_over_coordinates():
    metrics = position_metric_collection()
    metrics.update(torch.tensor([[3.0, 4.0, 0.0]]), torch.zeros(1, 3))
    metrics.update(torch.zeros(1, 3), torch.zeros(1, 3))
    # distances 5 and 0 -> sqrt((25 + 0) / 2); the coordinate-wise RMSE would be 5/sqrt(6)
    assert float(metrics.compute()["rmse"]) == pytest.approx(np.sqrt(12.5))


def test_prefixed_clones_are_independent():
    base = position_metric_collection()
    train, val = base.clone(prefix="train_"), base.clone(prefix="val_")
    train.update(torch.ones(4, 3), torch.zeros(4, 3))
    val.update(torch.zeros(4, 3), torch.zeros(4, 3))
    assert float(train.compute()["train_rmse"]) == pytest.approx(np.sqrt(3))
    assert float(val.compute()["val_rmse"]) == 0.0


def test_the_training_metrics_agree_with_the_reports_numpy_ones(predictions):
    """The torch side (per epoch, across devices) and the numpy side (evaluation, SVR report)
    are two implementations of docs/thesis.md §6: the same names but the unit suffix, same
    numbers."""
    from stereo_lightning.evaluation.metrics import position_metrics as numpy_metrics

    predicted, true = predictions
    metrics = position_metric_collection()
    metrics.update(torch.tensor(predicted).float(), torch.tensor(true).float())
    values = {key: float(value) for key, value in metrics.compute().items()}
    expected = numpy_metrics(predicted, true)
    for key, value in values.items():
        numpy_key = key if key == "r2" else f"{key}_m"
        assert value == pytest.approx(expected[numpy_key], rel=1e-4), key

"""Every TensorBoard tag has its unit, and the units table names the tags as they are written."""

import numpy as np

from stereo_lightning.evaluation.metrics import position_metrics
from stereo_lightning.tasks.tag_units import tensorboard_name, unit_of, units_markdown


def test_the_svrs_metrics_read_as_the_networks_tags_and_each_has_a_unit():
    metrics = position_metrics(np.zeros((4, 3)), np.ones((4, 3)))
    names = {tensorboard_name(name) for name in metrics if name != "count"}
    assert {"rmse", "median", "p95", "r2", "bias_x"} <= names and "rmse_m" not in names
    for stage in ("train", "test", "holdout", "non_test"):
        missing = [name for name in names if unit_of(f"{stage}_{name}") is None]
        assert not missing, f"{stage}: no unit for {missing}"


def test_stageless_tags_are_listed_as_written():
    for tag in ("lr", "lr_cnn", "lr_head", "lr_group1", "hp_metric", "epoch"):
        assert unit_of(tag), tag
    table = units_markdown()
    assert "| `lr_cnn` |" in table and "frozen" in table and "`<stage>_lr`" not in table
    assert "`non_test`" in table and unit_of("val_rmse_epoch").startswith("m")

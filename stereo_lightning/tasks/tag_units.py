"""The unit of every TensorBoard tag the project writes, one table for CNN, CNN-LSTM, pose and
SVR runs.

Tags are ``<stage>_<metric>`` (stage: train, val, test; the SVR's splits too); the metric part
names the unit where it is not metres (``_deg``, ``_m``, a fraction, a count). Every run
writes this table once as the text entry ``units``, so a reader of TensorBoard never guesses.
"""

from __future__ import annotations

# metric (the tag without its stage) → unit
UNITS = {
    "rmse": "m (Euclidean, over x, y, z)",
    "rmse_x": "m",
    "rmse_y": "m",
    "rmse_z": "m",
    "mae": "m (mean absolute coordinate error)",
    "mae_x": "m",
    "mae_y": "m",
    "mae_z": "m",
    "bias_x": "m (mean signed error: predicted − true)",
    "bias_y": "m (mean signed error: predicted − true)",
    "bias_z": "m (mean signed error: predicted − true)",
    "mean_distance": "m (mean Euclidean error)",
    "rmse_pooled": "m (root of the mean squared error over samples and axes: RMSE / √3)",
    "rmse_axis_mean": "m (mean of the three per-axis RMSEs)",
    "median": "m (median Euclidean error)",
    "p95": "m (95th percentile of the Euclidean error)",
    "max": "m (largest Euclidean error)",
    "r2": "1 (coefficient of determination, mean over axes)",
    "r2_x": "1 (coefficient of determination of x)",
    "r2_y": "1 (coefficient of determination of y)",
    "r2_z": "1 (coefficient of determination of z)",
    "loss": "1 (MSE of the targets standardised by the train split's spread; pose: + terms)",
    "loss_position": "1 (standardised MSE)",
    "loss_attitude": "1 (squared Frobenius distance of rotation matrices)",
    "loss_nll": "nats per axis",
    "rotation_rmse_deg": "degrees (geodesic)",
    "rotation_p95_deg": "degrees (geodesic)",
    "roll_rmse_deg": "degrees",
    "pitch_rmse_deg": "degrees",
    "yaw_rmse_deg": "degrees",
    "coverage_1sigma": "fraction of per-axis errors within 1 σ",
    "coverage_2sigma": "fraction of per-axis errors within 2 σ",
    "nll": "nats per axis (σ and errors in metres)",
    "sigma_mean_m": "m",
}
# Tags without a stage.
STAGELESS = {
    "lr": "learning rate (Adam), per epoch",
    "lr_group<i>": "learning rate of parameter group i",
    "lr_head": "CNN-LSTM: learning rate of the LSTM and the dense head",
    "lr_cnn": "CNN-LSTM: learning rate of the CNN (cnn_lr_factor × lr); while the CNN is "
    "frozen in the warm-up epochs its weights do not move whatever this reads",
    "hp_metric": "m (the best val_rmse so far; written at each validation, so never a placeholder)",
    "epoch": "the epoch number (Lightning's own tag)",
}
STAGES = ("train_", "val_", "test_", "holdout_", "non_test_")
STAGE_NOTE = (
    "Stages: `train`, `val`, `test`; the SVR's `holdout` (its over-fit check) and `non_test` "
    "(train + holdout: the data its winner is refitted on, scored there)."
)


def tensorboard_name(metric: str) -> str:
    """A metric of ``evaluation.metrics`` (``rmse_m``) as a tag's metric part (``rmse``):
    metres are the tags' default unit, so the SVR's tags read as the networks' do."""
    return metric.removesuffix("_m") if metric.removesuffix("_m") in UNITS else metric


def unit_of(tag: str) -> str | None:
    if tag in STAGELESS:
        return STAGELESS[tag]
    if tag.startswith("lr_group"):
        return STAGELESS["lr_group<i>"]
    for stage in sorted(STAGES, key=len, reverse=True):  # non_test_ before test_
        if tag.startswith(stage):
            tag = tag[len(stage) :]
            break
    for suffix in ("_step", "_epoch"):  # Lightning's per-step and per-epoch copies
        if tag not in UNITS and tag.endswith(suffix):
            tag = tag[: -len(suffix)]
    return UNITS.get(tag)


def units_markdown() -> str:
    rows = [f"| `<stage>_{metric}` | {unit} |" for metric, unit in UNITS.items()]
    rows += [f"| `{tag}` | {unit} |" for tag, unit in STAGELESS.items()]
    note = "A tag ending in `_step` or `_epoch` is the per-step or per-epoch value of its metric."
    return "\n".join(["| tag | unit |", "|---|---|", *rows, "", STAGE_NOTE, note])


def short_unit(tag: str) -> str:
    """The unit alone ("m", "degrees", "1"), without its explanation; "" when unknown."""
    unit = unit_of(tag)
    return unit.split(" (")[0] if unit else ""


def metrics_table(metrics: dict[str, float]) -> str:
    """The metrics a test or validation printed, one per line with its unit."""
    width = max((len(tag) for tag in metrics), default=0)
    return "\n".join(
        f"  {tag:<{width}}  {value:>10.4f}  {short_unit(tag)}" for tag, value in metrics.items()
    )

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
    "p95": "m (95th percentile of the Euclidean error)",
    "r2": "1 (coefficient of determination, mean over axes)",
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
    "lr": "learning rate (Adam)",
    "hp_metric": "m (the best val_rmse of the run)",
}
STAGES = ("train_", "val_", "test_", "holdout_")


def unit_of(tag: str) -> str | None:
    for stage in STAGES:
        if tag.startswith(stage):
            tag = tag[len(stage) :]
            break
    if tag.startswith("lr_group"):
        tag = "lr"
    for suffix in ("_step", "_epoch"):  # Lightning's per-step and per-epoch copies
        if tag not in UNITS and tag.endswith(suffix):
            tag = tag[: -len(suffix)]
    return UNITS.get(tag)


def units_markdown() -> str:
    rows = [f"| `<stage>_{metric}` | {unit} |" for metric, unit in UNITS.items()]
    note = "A tag ending in `_step` or `_epoch` is the per-step or per-epoch value of its metric."
    return "\n".join(["| tag | unit |", "|---|---|", *rows, "", note])

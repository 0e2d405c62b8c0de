"""How the jobs' reports spell a figure: centimetres, intervals, row labels and the thesis's
numbers beside ours.

One precision for every figure in cm, a tenth (a millimetre): no test split here resolves
finer (the 90 % bootstrap intervals span centimetres), and one rule lets two reports'
figures be read against each other. The thesis's own figures are quoted as it gives them
(``THESIS_TEXT``). Rows are known by short ids (``yolo-mirror``, ``sgbm-icp``, …); their display
labels live in ``ROW_LABELS``, the one place a label is spelled, which the evaluation reports'
rows are also found by.
"""

from __future__ import annotations

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.evaluation.thesis import REPORTED
from stereo_lightning.evaluation.thesis import figure as thesis_figure

ROW_LABELS = {
    "yolo-thesis": "YOLO-inspired CNN, thesis recipe",
    "yolo-mirror": "YOLO-inspired CNN, + mirroring",
    "sgbm-icp": CLASSICAL_LABEL,
    "pose": "YOLO-inspired CNN + attitude + σ (beyond the thesis)",
    "cnn-lstm": "CNN-LSTM Transfer-train",
    "cnn-last-frame": "CNN on the last frame",
    "sgbm-icp-last-frame": "SGBM + ICP, last frame",
}

# What the thesis reports for the same models and data (its tables; test splits).
THESIS_M = {key: REPORTED[key].metres for key in ("yolo", "cnn_lstm", "classical")}
THESIS_TEXT = {
    key: thesis_figure(key) for key in ("yolo", "cnn_lstm", "cnn_last_frame", "classical")
}
# The thesis's figure read as the pooled per-coordinate RMSE (docs/thesis.md §6) is this many
# times smaller than the Euclidean RMSE of the same errors: its Euclidean twin is √3 × it.
POOLED_TO_EUCLIDEAN = 3**0.5


def cm(value) -> str:
    """A figure in metres, shown in cm to a millimetre ("—" where there is none)."""
    return "—" if value is None else f"{100 * value:.1f}"


def cm_interval(row: dict, key: str) -> str:
    """A summary row's figure in cm with its 90 % interval: '115.6 [110.1, 120.8]'."""
    low, high = row[f"{key}_interval_m"]
    return f"{cm(row[f'{key}_m'])} [{cm(low)}, {cm(high)}]"


def curve_id(fraction: float) -> str:
    return f"curve-{fraction:g}"


def curve_label(fraction: float) -> str:
    return f"YOLO-inspired CNN, {fraction:g} of train"


def label_of(row_id: str) -> str:
    if row_id.startswith("curve-"):
        return curve_label(float(row_id.removeprefix("curve-")))
    return ROW_LABELS[row_id]


def pooled_sentence(pooled: dict | None, unit: str, thesis_size: int) -> list[str]:
    """Where a learning curve reaches the thesis's figure read as a pooled per-coordinate
    RMSE (``pooled``: its ``target_m``, ``size_at_target`` and ``interval``)."""
    if not pooled or pooled.get("size_at_target") is None:
        return []
    reach = pooled["size_at_target"]
    bounds = pooled.get("interval")  # None where a point's predictions were missing
    spread = f" [{bounds[0]:,.0f}, {bounds[1]:,.0f}]" if bounds else ""
    return [
        "",
        f"Read as the pooled per-coordinate RMSE (docs/thesis.md §6), the thesis's figure is "
        f"{100 * pooled['target_m']:.2f} cm of Euclidean error: reached at {reach:,.0f} {unit}"
        f"{spread}, {reach / thesis_size:.1f}× the thesis's {thesis_size:,}.",
    ]

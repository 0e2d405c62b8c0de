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

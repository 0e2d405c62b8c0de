"""Residual plots: error against true value, one panel per axis (thesis figs 10, 17–20)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("agg")  # headless: training runs on machines without a display

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

AXES = ("x", "y", "z")


def residual_figure(
    predicted: np.ndarray, true: np.ndarray, title: str = "", *, against_range: bool = False
) -> Figure:
    """Predicted − true (m) against the true value (m) for x, y and z; (N, 3) arrays.

    With ``against_range`` a second row plots each axis's error against the range, the true x
    (the cameras look along +X), where the depth-dependent error of stereo shows.
    """
    predicted, true = np.asarray(predicted, float), np.asarray(true, float)
    errors = predicted - true
    rows = 2 if against_range else 1
    figure, panels = plt.subplots(
        rows, 3, figsize=(13, 3.8 * rows), constrained_layout=True, squeeze=False
    )
    for axis, name in enumerate(AXES):
        panel = panels[0, axis]
        _residual_panel(panel, true[:, axis], errors[:, axis], f"true {name} (m)", name)
        rmse = float(np.sqrt(np.mean(errors[:, axis] ** 2)))
        panel.set_title(f"{name}: RMSE {100 * rmse:.2f} cm")
        if against_range:
            _residual_panel(panels[1, axis], true[:, 0], errors[:, axis], "range, true x (m)", name)
    if title:
        figure.suptitle(title)
    return figure


def _residual_panel(panel, against: np.ndarray, errors: np.ndarray, xlabel: str, name: str):
    panel.scatter(against, errors, s=4, alpha=0.5, linewidths=0)
    panel.axhline(0.0, color="black", linewidth=0.8)
    panel.set_xlabel(xlabel)
    panel.set_ylabel(f"error in {name} (m)")
    panel.grid(alpha=0.3)


def save_figure(figure: Figure, path: Path) -> Path:
    """Write the figure as PNG (atomically) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.png")
    figure.savefig(tmp, dpi=110)
    tmp.replace(path)
    plt.close(figure)
    return path

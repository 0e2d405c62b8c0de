"""Residual plots: error against true value, one panel per axis (thesis figs 10, 17–20)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("agg")  # headless: training runs on machines without a display

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

AXES = ("x", "y", "z")


def residual_figure(predicted: np.ndarray, true: np.ndarray, title: str = "") -> Figure:
    """Predicted − true (m) against the true value (m) for x, y and z; (N, 3) arrays."""
    predicted, true = np.asarray(predicted, float), np.asarray(true, float)
    errors = predicted - true
    figure, panels = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    for axis, (panel, name) in enumerate(zip(panels, AXES, strict=True)):
        panel.scatter(true[:, axis], errors[:, axis], s=4, alpha=0.5, linewidths=0)
        panel.axhline(0.0, color="black", linewidth=0.8)
        rmse = float(np.sqrt(np.mean(errors[:, axis] ** 2)))
        panel.set_title(f"{name}: RMSE {100 * rmse:.2f} cm")
        panel.set_xlabel(f"true {name} (m)")
        panel.set_ylabel(f"error in {name} (m)")
        panel.grid(alpha=0.3)
    if title:
        figure.suptitle(title)
    return figure


def save_figure(figure: Figure, path: Path) -> Path:
    """Write the figure as PNG (atomically) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    figure.savefig(tmp, dpi=110)
    tmp.replace(path)
    plt.close(figure)
    return path

"""Residual plots: error against true value, one panel per axis (thesis figs 10, 17–20)."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import matplotlib

matplotlib.use("agg")  # headless: training runs on machines without a display

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from stereo_lightning.evaluation.calibration import temperature_text

AXES = ("x", "y", "z")


def residual_figure(
    predicted: np.ndarray, true: np.ndarray, title: str = "", *, against_range: bool = False
) -> Figure:
    """Predicted − true (m) against the true value (m) for x, y and z; (N, 3) arrays.

    With ``against_range`` a second row plots the error against the range, the true x (the
    cameras look along +X), where the depth-dependent error of stereo shows: the Euclidean
    error first (x against range is the panel above it), then y and z.
    """
    predicted, true = np.asarray(predicted, float), np.asarray(true, float)
    errors = predicted - true
    rows = 2 if against_range else 1
    figure, panels = plt.subplots(
        rows, 3, figsize=(13, 3.8 * rows), constrained_layout=True, squeeze=False
    )
    for axis, name in enumerate(AXES):
        panel = panels[0, axis]
        _residual_panel(panel, true[:, axis], errors[:, axis], f"true {name} (m)")
        panel.set_ylabel(f"error in {name} (m)")
        rmse = float(np.sqrt(np.mean(errors[:, axis] ** 2)))
        panel.set_title(f"{name}: RMSE {rmse:.3f} m")  # the axes' unit
    if against_range:
        distance = np.linalg.norm(errors, axis=1)
        _residual_panel(panels[1, 0], true[:, 0], distance, "range: true x (m)", zero=False)
        panels[1, 0].set_ylabel("Euclidean error (m)")
        panels[1, 0].set_title(f"all axes: RMSE {float(np.sqrt(np.mean(distance**2))):.3f} m")
        for axis in (1, 2):
            _residual_panel(panels[1, axis], true[:, 0], errors[:, axis], "range: true x (m)")
            panels[1, axis].set_ylabel(f"error in {AXES[axis]} (m)")
    if title:
        figure.suptitle(title)
    return figure


def _residual_panel(panel, against: np.ndarray, errors: np.ndarray, xlabel: str, zero=True):
    # Markers a reader sees (≈ 3 px at 110 dpi), translucent where thousands overlap.
    alpha = 0.6 if len(errors) < 2000 else 0.3
    panel.scatter(against, errors, s=10, alpha=alpha, linewidths=0)
    if zero:
        panel.axhline(0.0, color="black", linewidth=0.8)
    panel.set_xlabel(xlabel)
    panel.grid(alpha=0.3)


def plain_log_ticks(axes, xticks=None) -> None:
    """Log axes labelled in plain numbers (centimetres, pairs), not powers of ten: the y
    axis's minor ticks too, the x axis's none (they would run together), and ``xticks`` (the
    sizes a curve was measured at) where given."""
    import matplotlib.ticker

    plain = matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:,.0f}")
    axes.xaxis.set_major_formatter(plain)
    axes.yaxis.set_major_formatter(plain)
    axes.yaxis.set_minor_formatter(plain)
    axes.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    if xticks is not None:
        axes.set_xticks(sorted(xticks))


def save_figure(figure: Figure, path: Path, dpi: int = 110) -> Path:
    """Write the figure as PNG (atomically: a reader never sees half a file) and close it;
    its title goes into the PNG's ``Title`` text too, so a script can tell figures apart."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.png")
    figure.savefig(tmp, dpi=dpi, metadata={"Title": figure.get_suptitle()})
    tmp.replace(path)
    plt.close(figure)
    return path


def calibration_figure(residual: np.ndarray, sigma: np.ndarray, calibration: dict, title: str):
    """Three panels for a predicted per-axis σ: reliability (observed against nominal coverage
    of the central intervals), |error| against σ (binned by σ, per axis pooled), and
    risk–coverage (the RMSE of the most confident fraction kept). ``calibration`` is one entry
    of ``evaluation.calibration.calibration_metrics`` (its temperature is applied to σ)."""
    import matplotlib.pyplot as plt

    scaled = np.asarray(sigma) * np.asarray(calibration["temperature"])
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    nominal = calibration["reliability"]["nominal"]
    axes[0].plot([0, 1], [0, 1], ":", color="0.5", label="calibrated")
    axes[0].plot(nominal, calibration["reliability"]["observed"], "o-", label="observed")
    axes[0].set_xlabel("nominal coverage")
    axes[0].set_ylabel("share of errors inside")
    axes[0].legend(fontsize=8)
    error, spread = np.abs(np.asarray(residual)).ravel(), scaled.ravel()
    edges = np.quantile(spread, np.linspace(0, 1, 11))
    centres, rms = [], []
    for low, high in itertools.pairwise(edges):
        inside = (spread >= low) & (spread <= high)
        if inside.any():
            centres.append(float(np.median(spread[inside])))
            rms.append(float(np.sqrt(np.mean(error[inside] ** 2))))
    top = max(max(centres), max(rms)) * 1.1
    axes[1].plot([0, top], [0, top], ":", color="0.5", label="RMS error = σ")
    axes[1].plot(centres, rms, "o-", label="per σ decile")
    axes[1].set_xlabel("predicted σ (m)")
    axes[1].set_ylabel("RMS error (m)")
    axes[1].legend(fontsize=8)
    curve = calibration["risk_coverage"]
    axes[2].plot(curve["fraction"], curve["rmse_m"], "o-")
    axes[2].set_xlabel("fraction kept (most confident first)")
    axes[2].set_ylabel("RMSE of those kept (m)")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    figure.suptitle(f"{title} (T = {temperature_text(calibration['temperature'])})", fontsize=10)
    figure.tight_layout()
    return figure

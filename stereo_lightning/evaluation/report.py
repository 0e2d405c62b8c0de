"""The evaluation report: one JSON of every number, a Markdown summary and residual plots.

``build_report`` is pure (arrays in, a JSON-able dict out); the writers turn that dict into
files. Tables are in centimetres like the thesis's; the JSON keeps metres.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from stereo_lightning.evaluation.calibration import calibration_metrics, temperature_text
from stereo_lightning.evaluation.metrics import (
    DEFAULT_BAND_EDGES_M,
    PERCENTILE,
    band_metrics,
    position_metrics,
)
from stereo_lightning.evaluation.predictions import Predictions
from stereo_lightning.rotations import rotation_metrics
from stereo_lightning.studio.camera import StereoRig

REPORT_JSON = "report.json"
REPORT_MARKDOWN = "report.md"


def latency_summary(latency_ms: np.ndarray | None) -> dict | None:
    if latency_ms is None:
        return None
    latency_ms = latency_ms[np.isfinite(latency_ms)]  # a model may not time every sample
    if len(latency_ms) == 0:
        return None
    return {
        "median_ms": float(np.median(latency_ms)),
        "p95_ms": float(np.percentile(latency_ms, PERCENTILE)),
        "mean_ms": float(np.mean(latency_ms)),
        "timed": len(latency_ms),
    }


def model_report(
    predictions: Predictions,
    rig: StereoRig | None,
    edges,
    temperature: float | None = None,
    sigma_threshold_m: float | None = None,
) -> dict:
    focal = rig.focal_px if rig is not None else None
    baseline = rig.baseline_m if rig is not None else None
    report = {
        "label": predictions.label,
        "overall": position_metrics(predictions.predicted, predictions.true),
        "bands": band_metrics(predictions.predicted, predictions.true, edges, focal, baseline),
        "latency": latency_summary(predictions.latency_ms),
    }
    if predictions.attitude_pred is not None and predictions.attitude_true is not None:
        report["attitude"] = rotation_metrics(predictions.attitude_pred, predictions.attitude_true)
        report["zero_rotation"] = rotation_metrics(
            np.zeros_like(predictions.attitude_true), predictions.attitude_true
        )
    if predictions.sigma is not None:
        residual = predictions.predicted - predictions.true
        raw = calibration_metrics(residual, predictions.sigma, threshold_m=sigma_threshold_m)
        report["calibration"] = {"raw": raw}
        if temperature is not None:
            report["calibration"]["calibrated"] = calibration_metrics(
                residual, predictions.sigma, temperature, sigma_threshold_m
            )
    return report


def build_report(
    models: list[Predictions],
    rig: StereoRig | None,
    dataset: str,
    sources: list[str] | None = None,
    edges=DEFAULT_BAND_EDGES_M,
    temperatures: dict[str, float] | None = None,
    sigma_threshold_m: float | None = None,
    calibration_method: str = "nll",
) -> dict:
    report = {
        "dataset": dataset,
        "calibration_method": calibration_method,
        "band_edges_m": [float(e) for e in edges],
        "rig": None
        if rig is None
        else {
            "focal_px": rig.focal_px,
            "baseline_m": rig.baseline_m,
            "resolution": [rig.width, rig.height],
        },
        "models": [
            model_report(p, rig, edges, (temperatures or {}).get(p.label), sigma_threshold_m)
            for p in models
        ],
    }
    for entry, source in zip(report["models"], sources or [], strict=False):
        entry["source"] = source
    return report


def _cm(value) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{100 * value:.2f}"


def _num(value, digits=4) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def markdown(report: dict) -> str:
    lines = [f"# Evaluation on `{report['dataset']}`", ""]
    rig = report["rig"]
    if rig:
        width, height = rig["resolution"]
        lines += [
            f"Rig: {width}×{height} px, f = {rig['focal_px']:.2f} px, B = {rig['baseline_m']} m. "
            "Errors in cm; RMSE is of the Euclidean error, pooled RMSE the root of the "
            "mean squared error over samples and axes (RMSE/√3) and axis-mean RMSE the "
            "mean of the per-axis RMSEs: the two per-coordinate readings (docs/thesis.md §6); "
            "R² is scikit-learn's uniform average over the axes; "
            "disparity pixels convert "
            "each sample's depth (x) error dZ at depth Z to f·B·dZ/Z² at the dataset's "
            "resolution.",
            "",
        ]
    else:
        lines += ["The dataset card records no rig: no disparity-pixel figures.", ""]
    lines += [
        "| model | n | RMSE | pooled RMSE | axis-mean RMSE | RMSE x | RMSE y | RMSE z | MAE "
        "| p95 | R² | latency median / p95 (ms) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for model in report["models"]:
        m = model["overall"]
        latency = model["latency"]
        timing = f"{latency['median_ms']:.1f} / {latency['p95_ms']:.1f}" if latency else "—"
        lines.append(
            f"| {model['label']} | {m['count']} | {_cm(m['rmse_m'])} | "
            f"{_cm(m.get('rmse_pooled_m'))} | {_cm(m.get('rmse_axis_mean_m'))} | "
            f"{_cm(m['rmse_x_m'])} | "
            f"{_cm(m['rmse_y_m'])} | {_cm(m['rmse_z_m'])} | {_cm(m['mae_m'])} | "
            f"{_cm(m['p95_m'])} | {_num(m['r2'])} | {timing} |"
        )
    lines += ["", "## By range band (true x)", ""]
    header = "| model | band | n | RMSE | RMSE x | p95 |"
    rule = "|---|---|---:|---:|---:|---:|"
    if rig:
        header += " depth error (px disparity, RMSE / p95) | 1 px of disparity (m, near–far) |"
        rule += "---:|---:|"
    lines += [header, rule]
    for model in report["models"]:
        # A band no sample of the split falls in (20–50 m on a 12–20 m set) says nothing: the
        # JSON keeps it (count 0), the table leaves it out.
        for band in (b for b in model["bands"] if b["count"] > 0):
            row = (
                f"| {model['label']} | {band['band']} | {band['count']} | "
                f"{_cm(band.get('rmse_m'))} | {_cm(band.get('rmse_x_m'))} | "
                f"{_cm(band.get('p95_m'))} |"
            )
            if rig:
                row += (
                    f" {_num(band.get('disparity_rmse_px'), 3)} / "
                    f"{_num(band.get('disparity_p95_px'), 3)} | "
                    f"{band['pixel_m_at_low']:.2f}–{band['pixel_m_at_high']:.2f} |"
                )
            lines.append(row)
    lines += attitude_section(report) + uncertainty_section(report)
    lines += [
        f"![{m['label']} σ calibration]({calibration_plot_name(m['label'])})"
        for m in report["models"]
        if "calibration" in m
    ]
    lines += ["", "## Residuals", ""]
    for model in report["models"]:
        lines.append(f"![{model['label']}]({residual_plot_name(model['label'])})")
    return "\n".join(lines) + "\n"


def _table_section(title: str, text: str, columns: str, alignment: str) -> list[str]:
    """A section's first lines: its heading, one paragraph, then its table's head."""
    return ["", f"## {title}", "", text, "", columns, alignment]


def _models_section(report: dict, key: str, lines_of) -> list[str]:
    """``lines_of(report, models)`` for the models whose entry has ``key``; none: no lines."""
    models = [m for m in report["models"] if key in m]
    return lines_of(report, models) if models else []


def attitude_section(report: dict) -> list[str]:
    return _models_section(report, "attitude", _attitude_lines)


def _attitude_lines(report: dict, with_attitude: list[dict]) -> list[str]:
    lines = _table_section(
        "Attitude (degrees)",
        "Geodesic error: the single turn between the predicted and the true attitude.",
        "| model | geodesic RMSE | median | p95 | roll RMSE / p95 | pitch RMSE / p95 "
        "| yaw RMSE / p95 |",
        "|---|---:|---:|---:|---:|---:|---:|",
    )
    rows = [(m["label"], m["attitude"]) for m in with_attitude]
    rows.append(("predicting zero rotation", with_attitude[0]["zero_rotation"]))
    for label, a in rows:
        angles = " | ".join(
            f"{a[f'{n}_rmse_deg']:.2f} / {a[f'{n}_p95_deg']:.2f}" for n in ("roll", "pitch", "yaw")
        )
        lines.append(
            f"| {label} | {a['rotation_rmse_deg']:.2f} | {a['rotation_median_deg']:.2f} | "
            f"{a['rotation_p95_deg']:.2f} | {angles} |"
        )
    return lines


TEMPERATURE_TEXT = {
    "nll": "least Gaussian NLL there",
    "coverage": "putting 68.3 % of its per-axis errors inside 1σ",
    "coverage-per-axis": "putting 68.3 % of each axis's errors inside its 1σ, T for x / y / z",
}


def uncertainty_section(report: dict) -> list[str]:
    return _models_section(report, "calibration", _uncertainty_lines)


def _uncertainty_lines(report: dict, with_sigma: list[dict]) -> list[str]:
    lines = _table_section(
        "Uncertainty",
        "Share of per-axis errors inside 1σ and 2σ (a calibrated Gaussian: 68.3 % and 95.4 %); "
        "calibrated: σ times a temperature fitted on the validation split"
        f" ({TEMPERATURE_TEXT[report.get('calibration_method', 'nll')]}). Risk–coverage: the "
        "RMSE (cm) of the most confident half, and of all.",
        "| model | σ | T | within 1σ | within 2σ | NLL | RMSE, 50 % kept | RMSE, all "
        "| flagged (‖σ‖ > threshold) | RMSE of the rest |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    )
    for model in with_sigma:
        for name, c in model["calibration"].items():
            curve = dict(zip(c["risk_coverage"]["fraction"], c["risk_coverage"]["rmse_m"],
                             strict=True))  # fmt: skip
            half = curve.get(0.5, float("nan"))
            flags = c.get("flags")
            flagged = (
                f"{100 * flags['flagged_fraction']:.1f} % at {flags['threshold_m']:g} m | "
                f"{_cm(flags['kept_rmse_m'])} |"
                if flags
                else "— | — |"
            )
            lines.append(
                f"| {model['label']} | {name} | {temperature_text(c['temperature'])} | "
                f"{100 * c['coverage_1sigma']:.1f} % | {100 * c['coverage_2sigma']:.1f} % | "
                f"{c['nll']:.3f} | {_cm(half)} | {_cm(curve[1.0])} | {flagged}"
            )
    return lines


def calibration_plot_name(label: str) -> str:
    return residual_plot_name(label).replace("residuals_", "calibration_", 1)


def residual_plot_name(label: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
    return f"residuals_{safe}.png"


def finite_or_null(value):
    """Strict JSON has no NaN: an undefined number (R² of a constant axis) becomes null."""
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value


def write_report(report: dict, models: list[Predictions], out: Path) -> list[Path]:
    """Write report.json, report.md and one residual PNG per model into ``out``.

    Each file goes to a temporary name first, so an interrupted run leaves the previous report
    whole.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def commit(tmp: Path, final: Path):
        os.replace(tmp, final)
        written.append(final)

    # Late import: matplotlib is only needed for the figures, not to build the report.
    from stereo_lightning.evaluation.plots import calibration_figure, residual_figure, save_figure

    entries = {m["label"]: m for m in report["models"]}
    for predictions in models:
        calibration = entries.get(predictions.label, {}).get("calibration")
        if predictions.sigma is None or not calibration:
            continue
        chosen = calibration.get("calibrated") or calibration["raw"]
        figure = calibration_figure(
            predictions.predicted - predictions.true, predictions.sigma, chosen,
            f"{predictions.label}: σ calibration",
        )  # fmt: skip
        written.append(save_figure(figure, out / calibration_plot_name(predictions.label)))

    for predictions in models:
        figure = residual_figure(
            predictions.predicted,
            predictions.true,
            title=f"{predictions.label}: predicted − true",
            against_range=True,
        )
        written.append(save_figure(figure, out / residual_plot_name(predictions.label)))
    for name, text in (
        (REPORT_JSON, json.dumps(finite_or_null(report), indent=2, allow_nan=False) + "\n"),
        (REPORT_MARKDOWN, markdown(report)),
    ):
        final = out / name
        tmp = final.with_name(f".{name}.tmp-{os.getpid()}")
        tmp.write_text(text)
        commit(tmp, final)
    # A replaced report's figures of models it no longer holds would sit beside it as if
    # they were its own: only this report's figures stay (the report itself is written).
    for stale in [*out.glob("residuals_*.png"), *out.glob("calibration_*.png")]:
        if stale not in written:
            stale.unlink(missing_ok=True)
    return written

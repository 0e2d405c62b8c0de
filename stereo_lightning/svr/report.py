"""What a fitted run leaves beside its model: the JSON report, residual plots (thesis fig. 5),
TensorBoard scalars, text and figures, and prediction tables."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from stereo_lightning.dataset.atomic import write_atomically, write_table
from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.evaluation.report import finite_or_null


def write_json(data: dict, path: Path) -> None:
    """Strict JSON, atomically: an undefined metric (R² of a constant axis) is null."""
    text = json.dumps(finite_or_null(data), indent=2, allow_nan=False, default=_jsonable)
    write_atomically(path, lambda tmp: tmp.write_text(text + "\n"))


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def write_predictions(
    path: Path, sample_ids: np.ndarray, split: str, true: np.ndarray, predicted: np.ndarray
) -> None:
    """The prediction file every model of the project writes (`stereo_lightning.evaluation.
    predictions`): sample_id, split, x/y/z_pred, x/y/z_true, metres."""
    table = predictions_table(sample_ids, predicted, true, split=split)
    write_table(table, path)


def candidates_markdown(rows: list[dict]) -> str:
    """Thesis tables 2 and 3 in one: hyper-parameters, holdout ("validation") and train RMSE."""
    lines = [
        "| # | model | holdout RMSE (m) | train RMSE (m) | CV val RMSE (m) | CV train RMSE (m) |",
        "|---|---|---|---|---|---|",
    ]
    for rank, row in enumerate(rows, 1):
        lines.append(
            f"| {rank} | {row['name']} | {row['holdout_rmse']:.4f} | {row['train_rmse']:.4f} | "
            f"{row['cv_validation_rmse']:.4f} | {row['cv_train_rmse']:.4f} |"
        )
    return "\n".join(lines)


def write_figures_and_tensorboard(
    out_dir: Path, report: dict, curves: dict[str, tuple[np.ndarray, np.ndarray]]
) -> dict[str, str]:
    """Residual figures per curve name ("train", "test": (predicted, true)) as PNG and to
    TensorBoard, with the report's metrics and candidate tables. Returns the PNG names."""
    # Late imports: matplotlib and torch's writer are only needed here, not to predict.
    from torch.utils.tensorboard import SummaryWriter

    from stereo_lightning.evaluation.plots import residual_figure, save_figure
    from stereo_lightning.tasks.tag_units import tensorboard_name, units_markdown

    pngs = {}
    writer = SummaryWriter(log_dir=str(out_dir / "tensorboard"))
    try:
        for split, metrics in report["metrics"].items():
            for name, value in metrics.items():
                if name != "count":
                    writer.add_scalar(f"{split}_{tensorboard_name(name)}", value, 0)
        writer.add_text("units", units_markdown(), 0)
        writer.add_text("winner", report["winner"]["name"], 0)
        writer.add_text("top_candidates", candidates_markdown(report["top_candidates"]), 0)
        if report["removed_overfitters"]:
            writer.add_text(
                "removed_overfitters", candidates_markdown(report["removed_overfitters"]), 0
            )
        for split, (predicted, true) in curves.items():
            title = f"{report['winner']['name']}: {split} residuals"
            figure = residual_figure(predicted, true, title=title)
            writer.add_figure(f"residuals_{split}", figure, 0, close=False)
            name = f"residuals_{split}.png"
            save_figure(figure, out_dir / name)
            pngs[split] = name
    finally:
        writer.close()
    return pngs

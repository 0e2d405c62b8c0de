"""``python -m stereo_lightning.evaluation``: score prediction files against a dataset.

    python -m stereo_lightning.evaluation --data datasets/X --out reports/X \\
        --predictions runs/yolo/test.parquet classical.parquet --labels YOLO "SGBM + ICP"

Each predictions file is a Parquet of ``sample_id, x_pred, y_pred, z_pred, x_true, y_true,
z_true`` (and optionally ``latency_ms``), as the training CLI's ``predict`` and
``python -m stereo_lightning.classical`` write. To score a checkpoint, run ``predict`` on it
first; the Makefile's ``evaluate`` target chains the two.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset, DatasetError
from stereo_lightning.dataset.manifest import SPLITS, manifest_dataset_name
from stereo_lightning.errors import InputError, exit_on_input_error
from stereo_lightning.evaluation.calibration import TEMPERATURE_METHODS
from stereo_lightning.evaluation.metrics import DEFAULT_BAND_EDGES_M, bands_from_edges
from stereo_lightning.evaluation.predictions import (
    check_against_manifest,
    read_predictions,
    select_split,
)
from stereo_lightning.evaluation.report import REPORT_MARKDOWN, build_report, write_report
from stereo_lightning.output_guard import refuse_destructive_output


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.evaluation"),
        description="Report RMSE, per-axis RMSE, MAE, R², p95 and range bands of predictions.",
    )
    p.add_argument("--data", type=Path, required=True, help="dataset folder (manifest + card)")
    p.add_argument("--out", type=Path, required=True, help="report folder (created)")
    p.add_argument(
        "--predictions", type=Path, nargs="+", required=True, help="prediction Parquet files"
    )
    p.add_argument("--labels", nargs="+", help="one name per predictions file (default: stem)")
    p.add_argument(
        "--split",
        choices=SPLITS,
        help="score only the samples the manifest puts in this split (default: every row)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a report already in --out")
    p.add_argument(
        "--bands",
        type=float,
        nargs="+",
        default=list(DEFAULT_BAND_EDGES_M),
        help="range band edges in metres of true x (default: 12 20 30 50)",
    )
    p.add_argument(
        "--sigma-threshold",
        type=float,
        metavar="METRES",
        help="flag predictions whose ‖σ‖ exceeds this and report the RMSE of the rest",
    )
    p.add_argument(
        "--calibration-method",
        choices=TEMPERATURE_METHODS,
        default="nll",
        help="how the temperature is fitted: nll (least Gaussian NLL; set by the largest "
        "errors) or coverage (68.3 %% of the per-axis errors inside 1σ; for heavy tails)",
    )
    p.add_argument(
        "--calibration-split",
        default="val",
        help="fit a temperature on predicted sigmas on this split's rows, when a predictions "
        "file has sigmas and such rows (default val; 'none' to skip)",
    )
    return p


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.calibration_split == "none":
        args.calibration_split = None
    report_path = run(args)
    print(f"wrote {report_path}")
    return 0


def calibration_temperature(predictions, manifest, args, source: str) -> float | None:
    """The σ temperature fitted on the file's ``--calibration-split`` rows, if it has σ and
    such rows (predict with ``--data.init_args.predict_split all`` to have them)."""
    from stereo_lightning.evaluation.calibration import fit_temperature

    split = args.calibration_split
    if predictions.sigma is None or split is None or split == args.split:
        return None
    try:
        held_out = select_split(predictions, manifest, split, source)
    except DatasetError:
        return None
    return fit_temperature(
        held_out.predicted - held_out.true, held_out.sigma, args.calibration_method
    )


def run(args) -> Path:
    labels = args.labels or [path.stem for path in args.predictions]
    if len(labels) != len(args.predictions):
        raise InputError(
            f"--labels names {len(labels)} model(s) for {len(args.predictions)} predictions file(s)"
        )
    if len(set(labels)) != len(labels):
        raise InputError("--labels must be distinct")
    bands_from_edges(args.bands)  # refuse bad edges before reading anything
    refuse_destructive_output(args.out, [args.data, *args.predictions], folder=True)
    existing = Path(args.out) / REPORT_MARKDOWN
    if existing.exists() and not args.overwrite:
        raise InputError(
            f"{existing} exists; pass --overwrite to replace it or choose another --out"
        )
    data = Dataset(args.data)
    card, rig, manifest = data.card(), data.rig(required=False), data.labels()
    models, temperatures = [], {}
    for path, label in zip(args.predictions, labels, strict=True):
        predictions = read_predictions(path, label)
        check_against_manifest(predictions, manifest, str(path))
        temperature = calibration_temperature(predictions, manifest, args, str(path))
        if temperature is not None:
            temperatures[label] = temperature
        if args.split is not None:
            predictions = select_split(predictions, manifest, args.split, str(path))
        else:  # every split the file was predicted on, each whole
            for split in sorted(
                set(predictions.split.tolist()) if predictions.split is not None else ()
            ):
                select_split(predictions, manifest, split, str(path))
        models.append(predictions)
    dataset = card.get("name") or manifest_dataset_name(args.data) or str(args.data)
    if args.split is not None:
        dataset = f"{dataset} ({args.split})"
    if args.sigma_threshold is not None and not args.sigma_threshold > 0:
        raise InputError(f"--sigma-threshold must be positive, got {args.sigma_threshold}")
    report = build_report(
        models, rig, dataset, [str(p) for p in args.predictions], args.bands, temperatures,
        args.sigma_threshold, args.calibration_method,
    )  # fmt: skip
    write_report(report, models, args.out)
    return Path(args.out) / REPORT_MARKDOWN

"""``stereo-lightning track``: per-frame estimates of a sequence set, tracked over time.

    stereo-lightning track --data datasets/rnn-12-20-medium --predictions frames.parquet \\
        --out tracked.parquet [--smooth] [--all-frames]

``--predictions``: any model's estimates of every frame of the sequences (the key points',
the hybrid's, ``stereo-lightning estimate``'s), with σ where it has one. Each sequence is run
through the constant-velocity filter (``tracking.kalman``) in time order; the output holds
the tracked estimate and its σ at the last frame of each sequence (the frame the thesis's
CNN-LSTM is scored on), or at every frame with ``--all-frames``, in the predictions format
``evaluate`` reads. ``--smooth`` runs the offline smoother instead (every frame sees the whole
sequence; the last frame is the filter's).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stereo_lightning.console import program
from stereo_lightning.errors import InputError, check_parquet_out, exit_on_input_error
from stereo_lightning.tracking.kalman import Measurement, MotionModel, smooth, track

TIME_COLUMN = "time"  # the manifest's seconds since the sequence's first frame


def parser() -> argparse.ArgumentParser:
    found = argparse.ArgumentParser(prog=program("python -m stereo_lightning.tracking"),
                                    description=__doc__.splitlines()[0])  # fmt: skip
    found.add_argument("--data", type=Path, required=True, help="the sequence set")
    found.add_argument("--predictions", type=Path, required=True, help="per-frame estimates")
    found.add_argument("--out", type=Path, required=True, help="tracked estimates (.parquet)")
    found.add_argument("--overwrite", action="store_true")
    found.add_argument("--smooth", action="store_true", help="the offline smoother")
    found.add_argument("--all-frames", action="store_true", help="every frame, not the last")
    found.add_argument("--acceleration-sigma", type=float, nargs=3, metavar=("X", "Y", "Z"),
                       help="the white acceleration's σ per position axis, m/s² (default: "
                       "the motion model's)")  # fmt: skip
    found.add_argument("--sigma-scale", type=float, nargs=3, metavar=("X", "Y", "Z"),
                       help="multiply each frame's σ per axis before it is fused (e.g. the "
                       "per-axis temperature evaluate fitted on validation frames)")  # fmt: skip
    return found


def tracked_table(data, predictions: Path, model: MotionModel, smoothed=False, all_frames=False,
                  sigma_scale=None):  # fmt: skip
    from stereo_lightning.dataset import DatasetError
    from stereo_lightning.evaluation.predictions import (
        SIGMA_COLUMNS,
        predictions_table,
        read_predictions,
    )
    from stereo_lightning.rotations import ANGLES

    found = read_predictions(predictions, "per-frame")
    manifest = data.manifest(["sample_id", "sequence_id", TIME_COLUMN, "split"])
    times = manifest.column(TIME_COLUMN).to_numpy()
    row_of = {int(s): i for i, s in enumerate(found.sample_ids.tolist())}
    frames_of: dict[int, list[int]] = {}
    for i, (sample, sequence) in enumerate(zip(manifest.column("sample_id").to_pylist(),
                                               manifest.column("sequence_id").to_pylist(),
                                               strict=True)):  # fmt: skip
        if sample in row_of:
            frames_of.setdefault(sequence, []).append(i)
    if not frames_of:
        raise DatasetError(f"{predictions}: none of its samples is a frame of {data.root}")
    sample_ids = manifest.column("sample_id").to_numpy()
    splits = manifest.column("split").to_pylist()
    attitude = found.attitude_pred if found.attitude_pred is not None else np.zeros_like(
        found.predicted)  # fmt: skip
    sigma = found.sigma
    if sigma is None:  # a file without σ speaks through its own error, as the hybrid reads it
        sigma = np.broadcast_to(np.sqrt(np.mean((found.predicted - found.true) ** 2, axis=0)),
                                found.predicted.shape)  # fmt: skip
    if sigma_scale is not None:  # a calibrated measurement noise
        sigma = sigma * np.asarray(sigma_scale, dtype=float)
    rows = {"sample_id": [], "split": [], "predicted": [], "true": [], "attitude": [],
            "attitude_true": [], "sigma": [], "fused": [], "restarted": []}  # fmt: skip
    for sequence in sorted(frames_of):
        order = sorted(frames_of[sequence], key=lambda i: times[i])
        if len(order) > 1 and np.any(np.diff(times[order]) <= 0):
            raise DatasetError(f"{data.root}: sequence {sequence} has two frames at one time")
        picked = [row_of[int(sample_ids[i])] for i in order]
        frames = [Measurement(float(times[i]), found.predicted[r], attitude[r], sigma[r])
                  for i, r in zip(order, picked, strict=True)]  # fmt: skip
        estimates = (smooth if smoothed else track)(frames, model)
        kept = range(len(order)) if all_frames else [len(order) - 1]
        for k in kept:
            e, r = estimates[k], picked[k]
            rows["sample_id"].append(int(sample_ids[order[k]]))
            rows["split"].append(splits[order[k]])
            rows["predicted"].append(e.position)
            rows["true"].append(found.true[r])
            rows["attitude"].append(e.attitude_deg)
            true_attitude = found.attitude_true
            rows["attitude_true"].append(np.zeros(3) if true_attitude is None else true_attitude[r])
            rows["sigma"].append(e.sigma_m)
            rows["fused"].append(e.fused)
            rows["restarted"].append(e.restarted)
    attitude_out, attitude_true = np.array(rows["attitude"]), np.array(rows["attitude_true"])
    sigma_out = np.array(rows["sigma"])
    return predictions_table(
        rows["sample_id"], np.array(rows["predicted"]), np.array(rows["true"]), rows["split"],
        metadata={"stereo_lightning.model": f"tracked ({'smoothed' if smoothed else 'filtered'})"
                  f" {predictions.name}",
                  "stereo_lightning.motion_model": json.dumps(model.__dict__)},
        extra={**{f"{a}_pred": attitude_out[:, k] for k, a in enumerate(ANGLES)},
               **{f"{a}_true": attitude_true[:, k] for k, a in enumerate(ANGLES)},
               **{name: sigma_out[:, k] for k, name in enumerate(SIGMA_COLUMNS)},
               "fused": np.array(rows["fused"]), "restarted": np.array(rows["restarted"])},
    )  # fmt: skip


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    from stereo_lightning.dataset import Dataset

    args = parser().parse_args(argv)
    check_parquet_out(args.out, args.overwrite, {"--predictions": args.predictions})
    model = MotionModel()
    if args.acceleration_sigma is not None:
        if min(args.acceleration_sigma) < 0:
            raise InputError("--acceleration-sigma must be at least 0")
        model = MotionModel(acceleration_sigma=(*args.acceleration_sigma,
                                                *model.acceleration_sigma[3:]))  # fmt: skip
    if args.sigma_scale is not None and min(args.sigma_scale) <= 0:
        raise InputError("--sigma-scale must be positive")
    count = write_tracked(Dataset(args.data), args.predictions, args.out, model, args.smooth,
                          args.all_frames, args.sigma_scale)  # fmt: skip
    print(f"wrote {args.out} ({count} tracked estimates)")
    return 0


def write_tracked(data, predictions: Path, out: Path, model: MotionModel | None = None,
                  smoothed=False, all_frames=False, sigma_scale=None) -> int:  # fmt: skip
    """The tracked table of ``predictions`` written to ``out`` atomically; its row count."""
    from stereo_lightning.dataset.atomic import write_table

    table = tracked_table(data, predictions, model or MotionModel(), smoothed, all_frames,
                          sigma_scale)  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    write_table(table, out)
    return table.num_rows


if __name__ == "__main__":
    sys.exit(main())

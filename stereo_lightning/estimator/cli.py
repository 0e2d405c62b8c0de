"""``stereo-lightning estimate``: the shipped estimator on one pair or on a dataset split.

    stereo-lightning estimate --left L.png --right R.png [--card datasets/X/dataset.json]
    stereo-lightning estimate --data datasets/X [--split test] --out predictions.parquet
    stereo-lightning estimate --sequence datasets/S [--split test] --out tracked.parquet

One pair prints one JSON line (position, attitude, σ, the path that answered, timings); a
dataset writes the predictions file ``evaluate`` reads (docs/data-format.md), with the
attitude, σ, path and per-pair latency. ``--weights`` takes other estimator weights (written
by scripts/ship_estimator.py), ``--finish none`` answers with the key points alone, and
``--no-average`` with the hybrid alone (by default its answer is averaged with the key points'
where the weights were calibrated for that).
``--sequence`` estimates every frame of a sequence set's split (written beside ``--out`` as
``<name>-frames.parquet``) and tracks each sequence over time (``stereo-lightning track``):
``--out`` holds the tracked estimate at the last frame of each sequence.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from stereo_lightning.console import program
from stereo_lightning.errors import InputError, check_writable_folder, exit_on_input_error
from stereo_lightning.estimator.estimator import DEFAULT_FINISH, FINISHES, PRECISION, Estimator
from stereo_lightning.keypoints.cascade import CASCADE_FROM_M

PROGRESS_EVERY = 50  # pairs between progress lines on stderr


def parser() -> argparse.ArgumentParser:
    found = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.estimator"),
        description=__doc__.splitlines()[0],
    )
    pair = found.add_argument_group("one pair")
    pair.add_argument("--left", type=Path, help="the left image (PNG or JPEG)")
    pair.add_argument("--right", type=Path, help="the right image")
    pair.add_argument("--card", type=Path,
                      help="dataset.json of the rig the pair was taken with (default: the "
                      "weights' training rig)")  # fmt: skip
    data = found.add_argument_group("a dataset")
    data.add_argument("--data", type=Path, help="a dataset folder (holding dataset.json)")
    data.add_argument(
        "--sequence", type=Path, help="a sequence set's folder: every frame estimated, then tracked"
    )
    data.add_argument("--split", default="test", help="split(s), comma-separated, or all")
    data.add_argument("--out", type=Path, help="the predictions file to write (.parquet)")
    data.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    data.add_argument("--limit", type=int, help="the first N pairs of the split only")
    found.add_argument("--weights", type=Path, help="estimator weights (default: the shipped)")
    found.add_argument(
        "--checkpoint",
        type=Path,
        help="a key-point run's checkpoint instead of weights, read as data: uncalibrated (no "
        "σ temperature, trust bound or ICP bias)",
    )
    found.add_argument("--finish", choices=FINISHES, default=DEFAULT_FINISH,
                       help="sgbm-icp: the key points start SGBM + ICP (the hybrid); none: "
                       "the key points alone")  # fmt: skip
    found.add_argument("--no-average", dest="average", action="store_false",
                       help="the hybrid's answer alone, not averaged with the key points' "
                       "(the default where the weights hold averaging weights for the "
                       "finish's resolution)")  # fmt: skip
    found.add_argument(
        "--cascade",
        nargs="?",
        type=float,
        const=CASCADE_FROM_M,
        metavar="FROM_M",
        help=f"look again at a receiver beyond FROM_M metres (default {CASCADE_FROM_M:g}) in the "
        "window around it, at the images' own resolution (a detector-then-landmarks cascade)",
    )
    return found


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.data is not None and args.sequence is not None:
        raise InputError("give --data or --sequence, not both")
    if args.data is not None or args.sequence is not None:
        if args.left or args.right or args.card:
            raise InputError("give --data/--sequence or --left/--right (with --card), not both")
        return estimate_dataset(args)
    if args.left is None or args.right is None:
        raise InputError("give --left and --right (one pair) or --data (a dataset)")
    estimator = load_estimator(args, args.card)
    found = estimator.estimate(read_rgb(args.left), read_rgb(args.right))
    print(json.dumps({**found, "finish": args.finish, "precision": PRECISION}))
    return 0


def estimate_dataset(args) -> int:
    from stereo_lightning.dataset import Dataset, DatasetError

    out = args.out
    if out is None or out.suffix != ".parquet":
        raise InputError(f"--out {out}: give the .parquet file to write")
    frames_out = out.with_name(f"{out.stem}-frames.parquet") if args.sequence else out
    for path in {out, frames_out}:
        if path.exists() and not args.overwrite:
            raise InputError(f"--out {path} exists; pass --overwrite or another --out")
    if args.limit is not None and args.limit < 1:
        raise InputError("--limit must be at least 1")
    check_writable_folder(out.parent)
    data = Dataset(args.sequence or args.data)
    rows = data.manifest().to_pylist()
    if args.split != "all":
        rows = [row for row in rows if row["split"] in args.split.split(",")]
    rows = rows[: args.limit] if args.limit else rows
    if not rows:
        raise DatasetError(f"{data.root}: split {args.split!r} is empty")
    estimator = load_estimator(args, data.card())
    found, began = [], time.perf_counter()
    for i, row in enumerate(rows, 1):
        left, right = (dataset_rgb(data, row[key]) for key in ("left_path", "right_path"))
        found.append(estimator.estimate(left, right))
        if i % PROGRESS_EVERY == 0 or i == len(rows):
            rate = i / (time.perf_counter() - began)
            print(f"[estimate] {i}/{len(rows)} pairs, {rate:.1f} pairs/s", file=sys.stderr)
    write_predictions(frames_out, rows, found, estimator, data.card().get("name", ""))
    if args.sequence is None:
        print(f"wrote {out} ({len(rows)} pairs)")
        return 0
    from stereo_lightning.tracking.cli import write_tracked

    count = write_tracked(data, frames_out, out)
    print(f"wrote {out} ({count} tracked sequences) and {frames_out} ({len(rows)} frames)")
    return 0


def load_estimator(args, card) -> Estimator:
    """The estimator of ``--weights`` (or of ``--checkpoint``, as uncalibrated weights) for
    the rig of ``card`` (a path or a card's dict; None: the weights' own)."""
    import tempfile

    if args.checkpoint is None:
        return Estimator.load(args.weights, card, args.finish, args.cascade, args.average)
    if args.weights is not None:
        raise InputError("give --weights or --checkpoint, not both")
    if card is None:
        raise InputError("--checkpoint needs --card (a checkpoint holds no rig)")
    from stereo_lightning.estimator.estimator import read_card
    from stereo_lightning.estimator.weights import uncalibrated_weights
    from stereo_lightning.models.errors import ModelError

    with tempfile.TemporaryDirectory(prefix="estimate-") as folder:
        try:
            weights = uncalibrated_weights(args.checkpoint, read_card(card),
                                           Path(folder) / "checkpoint.npz")  # fmt: skip
        except (OSError, ModelError) as error:
            raise InputError(f"--checkpoint {args.checkpoint}: {error}") from None
        return Estimator.load(weights, card, args.finish, args.cascade, args.average)


def write_predictions(out: Path, rows: list[dict], found: list[dict], estimator, dataset: str):
    from stereo_lightning.dataset.atomic import write_table
    from stereo_lightning.evaluation.predictions import SIGMA_COLUMNS, predictions_table
    from stereo_lightning.rotations import ANGLES

    def stacked(key):
        return np.array([f[key] for f in found], dtype=float)

    attitude, sigma = stacked("attitude_deg"), stacked("sigma_m")
    table = predictions_table(
        [row["sample_id"] for row in rows],
        stacked("position"),
        [[row["x"], row["y"], row["z"]] for row in rows],
        [row["split"] for row in rows],
        latency_ms=[f["timings_ms"]["total_ms"] for f in found],
        metadata={
            "stereo_lightning.model": f"estimator finish={estimator.finish}"
            + (f" cascade={estimator.cascade_from_m:g}m" if estimator.cascade_from_m else ""),
            "stereo_lightning.dataset": dataset,
            "stereo_lightning.model_card": json.dumps(estimator.model_card),
            "stereo_lightning.precision": PRECISION,
        },
        extra={
            **{f"{a}_pred": attitude[:, k] for k, a in enumerate(ANGLES)},
            **{f"{a}_true": [row[a] for row in rows] for a in ANGLES},
            **{name: sigma[:, k] for k, name in enumerate(SIGMA_COLUMNS)},
            "path": np.array([f["path"] for f in found], dtype=str),
            "low_confidence": np.array([f["low_confidence"] for f in found], dtype=bool),
            "averaged": np.array([f["averaged"] for f in found], dtype=bool),
        },
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    write_table(table, out)


def dataset_rgb(data, relative: str) -> np.ndarray:
    """One of a dataset's images as RGB, checked against its frame record as it is read (as
    every job reads a dataset's images)."""
    from stereo_lightning.classical.cli import read_dataset_image

    return np.ascontiguousarray(read_dataset_image(data, relative)[:, :, ::-1])


def read_rgb(path: Path) -> np.ndarray:
    """An image as H×W×3 uint8 RGB (what the network was trained on); one line where it is
    missing or unreadable."""
    from stereo_lightning.classical.cli import read_image

    return np.ascontiguousarray(read_image(Path(path))[:, :, ::-1])


if __name__ == "__main__":
    sys.exit(main())

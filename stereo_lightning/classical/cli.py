"""``python -m stereo_lightning.classical``: the SGBM + ICP baseline over a dataset split.

    python -m stereo_lightning.classical --data datasets/X --split test \\
        --out reports/X/classical.parquet [--bench-out benchmarks.json]

Writes the predictions Parquet in the training CLI's schema (``sample_id, split, x_pred,
y_pred, z_pred, x_true, y_true, z_true``) plus ``latency_ms`` (the whole pipeline per pair),
``sgbm_ms``, ``cloud_ms``, ``icp_ms``, ``sensed_points``, ``failed``, ``low_confidence`` and
ICP's attitude, ``roll/pitch/yaw_pred`` beside ``_true`` (degrees, the datasets' convention);
and beside it ``<name>.latency.json``, benchmark records (median and p95 of each stage). A
pair with too few sensed points to fit is *failed*: its prediction is the centre of the
dataset's range on the optical axis (what one knows without looking), so the RMSE counts it
instead of hiding it. A pair is *low-confidence* when it failed, when fewer than
``CloudParams.confident_points`` sensed points remain (the boom hides most of the receiver),
or when the free ICP fit turned beyond the dataset's rotation noise (√3 × ``rotation_noise_deg``
+ 3°; its position is then the fixed-attitude fit's): its prediction is still written and
counted in the RMSE; the flag says which rows to distrust. A dataset without rotation noise
is fitted with the attitude fixed.

The receiver's model cloud is ``<data>/receiver_points.npy``; when the dataset has none and
its receiver is the procedural one, it is sampled from ``studio.aircraft`` and written there
(with a .ply) first. The boom's pixels are masked from its known geometry when the dataset's
card says the boom was rendered.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereo_lightning.classical.hybrid import LearnedStarts, decide
from stereo_lightning.classical.icp import ICPParams
from stereo_lightning.classical.pipeline import (
    STAGES,
    ClassicalEstimator,
    CloudParams,
    NoReceiverError,
)
from stereo_lightning.classical.stereo import SGBMParams, num_disparities_for
from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset, DatasetError
from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.dataset.card import receiver_families
from stereo_lightning.dataset.manifest import SPLITS
from stereo_lightning.errors import InputError, check_writable_folder, exit_on_input_error
from stereo_lightning.evaluation.predictions import SIGMA_COLUMNS, predictions_table
from stereo_lightning.machine.benchrecord import emit, record
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.rotations import ANGLES, matrix_to_euler
from stereo_lightning.studio.aircraft import LENGTH_M, SPAN_M
from stereo_lightning.studio.asset_check import PNG_SIGNATURE, check_png_data
from stereo_lightning.studio.model_cloud import (
    ModelCloud,
    cloud_names,
    load_cloud,
    receiver_cloud,
    save_cloud,
)
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS as RIG_ERROR_COLUMNS
from stereo_lightning.studio.rig_error import RightCameraError

ALL_SPLITS = "all"
RIGS = ("nominal", "true")
# Beyond the farthest reference point, the receiver reaches at most its half-diagonal; past
# that margin the cloud holds only ground, sky and mismatches.
_FAR_MARGIN_M = 0.5 * float(np.hypot(LENGTH_M, SPAN_M)) + 2.0
_NEAR_MARGIN_M = 0.5 * LENGTH_M + 0.5  # the nose, with ±5° of yaw, ahead of the reference


def split_names(text: str) -> str:
    """``--split``: ``all``, one split, or splits joined by commas (checked one by one)."""
    names = text.split(",")
    if text == ALL_SPLITS or (names and all(n in SPLITS for n in names)):
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r}: give {ALL_SPLITS}, or split names from {', '.join(SPLITS)} joined by commas"
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.classical"),
        description="SGBM on the rectified pair → receiver point cloud → trimmed ICP.",
    )
    p.add_argument("--data", type=Path, required=True, help="dataset folder")
    p.add_argument(
        "--split", default="test", type=split_names,
        help=f"one of {', '.join([*SPLITS, ALL_SPLITS])}, or several joined by commas "
        "(val,test: the hybrid's σ can then be calibrated on val)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="predictions Parquet to write")
    p.add_argument("--limit", type=int, help="only the first N samples of the split")
    p.add_argument(
        "--last-frames",
        action="store_true",
        help="sequence datasets: only each sequence's last frame (what a CNN-LSTM predicts)",
    )
    p.add_argument(
        "--block-size",
        type=int,
        default=SGBMParams.block_size,
        help="SGBM's matching window, pixels a side (odd; default %(default)s)",
    )
    p.add_argument(
        "--trim",
        type=float,
        default=ICPParams.trim,
        help="the fraction of closest point pairs ICP keeps each iteration, in (0, 1] "
        "(default %(default)s)",
    )
    p.add_argument("--no-boom-mask", action="store_true", help="keep the boom's pixels")
    p.add_argument(
        "--rig",
        choices=RIGS,
        default="nominal",
        help="the calibration SGBM assumes: the card's nominal rig (what a real system has) "
        "or each frame's true one (a miscalibrated dataset's manifest columns)",
    )
    p.add_argument(
        "--start-from",
        type=Path,
        help="a learned model's predictions of the same split: ICP also starts from each "
        "estimate (keeping the better residual), and where ICP fails or flags itself the "
        "learned estimate is the answer, with its σ (the hybrid; column `path` says which)",
    )
    p.add_argument(
        "--trust-sigma-m",
        type=float,
        help="with --start-from: trust an estimate the learned file vouches for (ICP only "
        "refines it, and the 5σ rule keeps it) only where its σ is no longer than this "
        "(metres; classical.hybrid.trust_bound fits one on a clean validation split)",
    )
    p.add_argument(
        "--sparse-within-sigmas",
        type=float,
        help="with --start-from: where ICP flags itself only for a thin cloud, keep its "
        "refinement of the learned start if it lies within this many lengths of the learned "
        "σ (default: the learned estimate answers every flagged pair)",
    )
    p.add_argument(
        "--window-margin-m",
        type=float,
        help="with --start-from: where an estimate is trusted, SGBM matches only the image "
        "box its receiver covers, grown by this many metres, up to the disparity of its "
        "nearest point this much nearer (default: the whole image, every disparity)",
    )
    p.add_argument("--bench-out", type=Path, help="also merge the latency records into this")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return p


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        path, failed, count = run(args)
    except ValueError as error:  # a bad parameter, or images of another size than the rig's
        raise InputError(str(error)) from None
    print(f"wrote {path} ({count} pairs, {failed} failed)")
    return 0


def model_cloud_for(root: Path, card: dict, family: str | None = None) -> ModelCloud:
    """The receiver cloud ICP aligns to: the dataset's (``receiver_points.npy``), or in a set
    that mixes families, the one of ``family`` (the row's ``receiver_family``)."""
    receiver = card.get("config", {}).get("scene", {}).get("receiver", {})
    families = receiver_families(card)
    mixed = family is not None and len(families) > 1
    path = Path(root) / cloud_names(family if mixed else None)[0]
    if path.is_file():
        return load_cloud(path)
    if receiver.get("model", "procedural") != "procedural":
        raise DatasetError(
            f"{path}: missing, and the receiver {receiver.get('model')!r} is not the "
            "procedural one, whose cloud could be sampled here"
        )
    cloud = receiver_cloud(family=family or families[0])
    scale = float(receiver.get("scale", 1.0))
    rotation = receiver.get("rotation_deg", [0.0, 0.0, 0.0])
    if scale != 1.0 or any(rotation):
        raise DatasetError(f"{root}: a scaled or turned procedural receiver is not supported")
    save_cloud(cloud, root, family if mixed else None)
    return cloud


def build_estimator(
    root: Path,
    card: dict,
    all_x: np.ndarray,
    block_size: int = SGBMParams.block_size,
    trim: float = ICPParams.trim,
    mask_boom: bool = True,
    family: str | None = None,
    window_margin_m: float | None = None,
) -> tuple[ClassicalEstimator, bool]:
    """The estimator for a dataset: its rig, its receiver's cloud, a disparity range from
    the nearest nose to the farthest tail of its labels' range, and the boom's mask when
    the boom was rendered. Returns it and whether the boom is masked."""
    rig, model = Dataset(root).rig(), model_cloud_for(root, card, family)
    depths = (float(np.min(all_x)), float(np.max(all_x)))
    return estimator_for_rig(rig, model, card, depths, block_size, trim, mask_boom,
                             window_margin_m)  # fmt: skip


def estimator_for_rig(
    rig, model: ModelCloud, card: dict, depths_m: tuple[float, float],
    block_size: int = SGBMParams.block_size, trim: float = ICPParams.trim, mask_boom=True,
    window_margin_m: float | None = None,
) -> tuple[ClassicalEstimator, bool]:  # fmt: skip
    """``build_estimator`` for a rig and a receiver cloud in hand: ``depths_m`` the nearest and
    farthest reference depth the receiver may be at; the boom and the rotation noise are the
    card's. Returns the estimator and whether the boom is masked."""
    nearest = max(1.0, depths_m[0] - _NEAR_MARGIN_M)
    sgbm = SGBMParams(num_disparities=num_disparities_for(rig, nearest), block_size=block_size)
    cloud = CloudParams(far_m=depths_m[1] + _FAR_MARGIN_M)
    with_boom = "boom" in card.get("degradations", []) and mask_boom
    # SGBM smears a near edge's disparity over half a block.
    dilate = sgbm.block_size // 2 + 1 if with_boom else None
    # The receiver turns by at most the noise about each axis (√3 × it in all); 3° of margin.
    # Without rotation noise the attitude is known: 0 fixes it.
    noise = float(card.get("config", {}).get("sampling", {}).get("rotation_noise_deg", 0.0))
    max_rotation = np.sqrt(3) * noise + 3.0 if noise > 0 else 0.0
    estimator = ClassicalEstimator(
        rig, model, sgbm, cloud, ICPParams(trim=trim), dilate, max_rotation_deg=max_rotation,
        window_margin_m=window_margin_m,
    )  # fmt: skip
    return estimator, with_boom


def _check_output(args) -> None:
    if args.out.suffix != ".parquet":
        raise ValueError(f"--out {args.out}: give a .parquet file")
    refuse_destructive_output(args.out, [args.data, args.start_from])
    if args.out.exists() and not args.overwrite:
        raise ValueError(f"--out {args.out} exists; pass --overwrite or another --out")
    check_writable_folder(args.out.parent)  # before the whole split runs, not after
    if args.limit is not None and args.limit < 1:
        raise ValueError("--limit must be at least 1")


def _check_args(args) -> None:
    if args.trust_sigma_m is not None and not args.trust_sigma_m > 0:
        raise InputError(f"--trust-sigma-m must be positive metres, got {args.trust_sigma_m}")
    if args.trust_sigma_m is not None and args.start_from is None:
        raise InputError("--trust-sigma-m needs --start-from (it bounds a learned file's trust)")
    if args.window_margin_m is not None and args.start_from is None:
        raise InputError("--window-margin-m needs --start-from (the window is a start's)")
    sparse = args.sparse_within_sigmas
    if sparse is not None and not sparse > 0:
        raise InputError(f"--sparse-within-sigmas must be positive, got {sparse}")
    if sparse is not None and args.start_from is None:
        raise InputError("--sparse-within-sigmas needs --start-from (it bounds by a learned σ)")
    _check_output(args)


def _chosen_rows(args, table) -> list[dict]:
    """The manifest rows of ``--split`` (``--last-frames``: each sequence's last), up to
    ``--limit``."""
    rows = table.to_pylist()
    if args.split != ALL_SPLITS:
        rows = [row for row in rows if row["split"] in args.split.split(",")]
    if args.last_frames:
        rows = last_frames(rows)
    if not rows:
        raise DatasetError(f"{args.data}: split {args.split!r} is empty")
    return rows[: args.limit] if args.limit else rows


@dataclass
class _Estimates:
    """run's answer for each row: the position, ICP's attitude as the datasets' (roll, pitch,
    yaw; a failed pair keeps the nominal zero, what one knows without looking), σ and the path
    (the hybrid's), each stage's time, the sensed points and the two flags."""

    predicted: np.ndarray
    attitude: np.ndarray
    sigma: np.ndarray
    paths: np.ndarray
    timings: dict[str, np.ndarray]
    sensed: np.ndarray
    failed: np.ndarray
    low_confidence: np.ndarray

    @classmethod
    def empty(cls, count: int) -> _Estimates:
        return cls(
            predicted=np.empty((count, 3)),
            attitude=np.zeros((count, 3)),
            sigma=np.zeros((count, 3)),
            paths=np.full(count, "classical", dtype=object),
            timings={stage: np.empty(count) for stage in STAGES},
            sensed=np.zeros(count, dtype=np.int64),
            failed=np.zeros(count, dtype=bool),
            low_confidence=np.zeros(count, dtype=bool),
        )

    def record(self, i: int, estimate, fallback: np.ndarray, error=None) -> None:
        """Row ``i``'s SGBM + ICP ``estimate``, or, where it found no receiver (``error``),
        the fallback position, flagged."""
        if estimate is None:
            self.failed[i], self.low_confidence[i], self.predicted[i] = True, True, fallback
            for stage in STAGES:
                self.timings[stage][i] = (error.timings_ms or {}).get(stage, np.nan)
            return
        self.predicted[i], self.sensed[i] = estimate.position, estimate.sensed_points
        self.attitude[i] = matrix_to_euler(estimate.rotation)
        self.low_confidence[i] = estimate.low_confidence
        for stage in STAGES:
            self.timings[stage][i] = estimate.timings_ms[stage]

    def decide(self, i: int, decision) -> None:
        """The hybrid's answer for row ``i`` (classical.hybrid.decide)."""
        self.predicted[i], self.attitude[i], self.sigma[i] = (
            decision.position,
            decision.attitude_deg,
            decision.sigma_m,
        )
        self.paths[i] = decision.path


def _estimate_rows(args, data: Dataset, rows, estimator_for, learned, fallback) -> _Estimates:
    """SGBM + ICP (from the learned starts, where given) on each row's pair."""
    found = _Estimates.empty(len(rows))
    for i, row in enumerate(rows):
        left, right = (read_dataset_image(data, row[key]) for key in ("left_path", "right_path"))
        told = None
        if args.rig == "true":
            told = RightCameraError.from_values(row[c] for c in RIG_ERROR_COLUMNS)
        estimator = estimator_for(row["receiver_family"])[0]
        start = learned.start(row["sample_id"]) if learned is not None else None
        search = learned is None or not learned.is_trusted(row["sample_id"])
        try:
            estimate = estimator.estimate(left, right, told, start=start, search=search)
        except NoReceiverError as error:
            estimate = None
            found.record(i, None, fallback, error)
        else:
            found.record(i, estimate, fallback)
        if learned is not None:
            answer = learned.answer(row["sample_id"])
            found.decide(i, decide(estimate, answer, not search, args.sparse_within_sigmas))
    return found


def _predictions_table(args, card: dict, rows, found: _Estimates, with_boom: bool, sgbm, hybrid):
    """The predictions file's table, its metadata saying how it was made."""
    metadata = {
        "stereo_lightning.model": "hybrid" if hybrid else "classical sgbm+icp",
        "stereo_lightning.dataset": card.get("name", ""),
        "stereo_lightning.boom_mask": str(with_boom),
        "stereo_lightning.rig": args.rig,
        "stereo_lightning.trust_sigma_m": str(args.trust_sigma_m),
        "stereo_lightning.sparse_within_sigmas": str(args.sparse_within_sigmas),
        "stereo_lightning.sgbm": json.dumps(sgbm.__dict__),
    }
    labels = np.array([[row["x"], row["y"], row["z"]] for row in rows])
    true_attitude = np.array([[row[a] for a in ANGLES] for row in rows], dtype=np.float64)
    return predictions_table(
        [row["sample_id"] for row in rows],
        found.predicted,
        labels,
        [row["split"] for row in rows],
        latency_ms=found.timings["total_ms"],
        metadata=metadata,
        extra={
            **{stage: found.timings[stage] for stage in STAGES if stage != "total_ms"},
            **{f"{a}_pred": found.attitude[:, k] for k, a in enumerate(ANGLES)},
            **{f"{a}_true": true_attitude[:, k] for k, a in enumerate(ANGLES)},
            "sensed_points": found.sensed,
            "failed": found.failed,
            "low_confidence": found.low_confidence,
            **(_hybrid_columns(found.paths, found.sigma) if hybrid else {}),
        },
    )


def run(args) -> tuple[Path, int, int]:
    _check_args(args)
    data = Dataset(args.data)
    card, table = data.card(), data.manifest()
    rows = _chosen_rows(args, table)
    all_x = table.column("x").to_numpy()
    estimators = {}

    def estimator_for(family: str | None) -> tuple[ClassicalEstimator, bool]:
        if family not in estimators:  # one per receiver family the rows hold
            estimators[family] = build_estimator(
                args.data, card, all_x, args.block_size, args.trim,
                mask_boom=not args.no_boom_mask, family=family,
                window_margin_m=args.window_margin_m,
            )  # fmt: skip
        return estimators[family]

    learned = None
    if args.start_from is not None:
        learned = LearnedStarts(args.start_from, args.trust_sigma_m)
        learned.check_covers(row["sample_id"] for row in rows)
    estimator, with_boom = estimator_for(rows[0]["receiver_family"])
    found = _estimate_rows(args, data, rows, estimator_for, learned, fallback_position(all_x))
    hybrid = learned is not None
    result = _predictions_table(args, card, rows, found, with_boom, estimator.sgbm, hybrid)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_table(result, args.out)
    rig = estimator.rig  # every family's estimator has the dataset's one rig
    name = card.get("name", "dataset")
    records = latency_records(found.timings, f"{rig.width}x{rig.height}", name)
    latency_path = args.out.with_suffix(".latency.json")
    latency_path.write_text(json.dumps(records, indent=2) + "\n")
    if args.bench_out:
        emit(records, args.bench_out)
    return args.out, int(found.failed.sum()), len(rows)


def _hybrid_columns(paths: np.ndarray, sigma: np.ndarray) -> dict:
    """What the hybrid adds: which path decided each pair, and its σ. ``failed`` and
    ``low_confidence`` stay ICP's own flags (the learned estimate answered those pairs)."""
    return {"path": paths.astype(str), **{n: sigma[:, k] for k, n in enumerate(SIGMA_COLUMNS)}}


def last_frames(rows: list[dict]) -> list[dict]:
    """The row of each sequence with the highest frame_index, in manifest order."""
    last: dict[int, dict] = {}
    for row in rows:
        kept = last.get(row["sequence_id"])
        if kept is None or row["frame_index"] > kept["frame_index"]:
            last[row["sequence_id"]] = row
    chosen = {id(row) for row in last.values()}
    return [row for row in rows if id(row) in chosen]


def latency_records(timings: dict[str, np.ndarray], resolution: str, dataset: str) -> list[dict]:
    records = []
    for stage in STAGES:
        values = timings[stage][np.isfinite(timings[stage])]
        if len(values) == 0:
            continue
        name = stage.removesuffix("_ms")
        for statistic, value in (("median", np.median(values)), ("p95", np.percentile(values, 95))):
            records.append(
                record(f"classical_{name}_{statistic}_ms_{dataset}_{resolution}", value, "ms")
            )
    return records


def fallback_position(all_x: np.ndarray) -> np.ndarray:
    """A pair SGBM + ICP cannot fit is predicted at the centre of the dataset's depth range, on
    the axis: what one knows without looking."""
    return np.array([float(all_x.min() + all_x.max()) / 2, 0.0, 0.0])


def read_image(path: Path) -> np.ndarray:
    """An image file as it is (BGR): one a user names, not a dataset's (read_dataset_image)."""
    try:
        data = Path(path).read_bytes()
        if data.startswith(PNG_SIGNATURE):  # checked whole first: libpng would print a line
            check_png_data(path, data)
    except OSError:
        raise DatasetError(f"{path}: missing or unreadable image") from None
    except ValueError as damaged:
        raise DatasetError(str(damaged)) from None
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"{path}: missing or unreadable image")
    return image


def read_dataset_image(data: Dataset, relative: str) -> np.ndarray:
    """One image of ``data``, its checksum checked against the render's record first (a
    swapped or linked image would give another pair's range without a word)."""
    raw = np.frombuffer(data.image_bytes(relative), dtype=np.uint8)
    image = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
    if image is None:
        raise DatasetError(f"{data.root / relative}: missing or unreadable image")
    return image

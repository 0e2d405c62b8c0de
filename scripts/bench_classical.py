"""Latency of the classical baseline (SGBM, point cloud, ICP, whole pipeline) per resolution.

    .venv/bin/python scripts/bench_classical.py --data datasets/A [datasets/B ...] \\
        [--pairs 20] [--out benchmarks.json]

Each dataset is timed at its own resolution (render a 320×180 and a 640×360 set to compare
them: `render_sequences.py --resolution 640x360`). One warm-up pair is run and not counted.
Records (stereo_lightning.machine.benchrecord):
classical_<stage>_<median|p95>_ms_<W>x<H>, wall clock per pair; the position RMSE over the
timed pairs is recorded too (classical_rmse_m_<dataset>_<W>x<H>), so a speed-up that breaks
the fit shows.

``--hybrid`` also times the live hybrid (inference.hybrid_pair: the stereo key-point network on
both images and its geometry, beside SGBM and the cloud on a second thread; then ICP from the
key-point start, and from its own search where the key points flag themselves) on the test
pairs: hybrid_<learned|sensing|fit|total>_<median|p95>_ms_<dataset>_<W>x<H>, and
``latency_hybrid_pair_ms``, the median total over every timed pair. The network has random
weights unless ``--keypoint-checkpoint`` names a trained one: its cost does not depend on them,
ICP's a little (a far start takes more iterations), so the record says which it was.
``--trust-from`` names the key points' own predictions on their clean validation split: the
hybrid then trusts a vouched-for start only within their σ bound
(``classical.hybrid.trust_bound``), as `make keypoints` scores it; the record gives the bound.
``--window-margin-m`` times the windowed hybrid (SGBM after the network, in the box a trusted
start's receiver covers; ``stereo.window_around``); the record gives the margin.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.classical.cli import build_estimator  # noqa: E402
from stereo_lightning.classical.pipeline import STAGES, NoReceiverError  # noqa: E402
from stereo_lightning.dataset import Dataset, DatasetError  # noqa: E402
from stereo_lightning.dataset.manifest import read_manifest  # noqa: E402
from stereo_lightning.machine.benchrecord import emit, record  # noqa: E402


def bench_dataset(root: Path, pairs: int) -> list[dict]:
    card = Dataset(root).card()
    table = read_manifest(root)
    rows = table.to_pylist()[: pairs + 1]
    estimator, _ = build_estimator(root, card, table.column("x").to_numpy())
    rig = estimator.rig
    timings = {stage: [] for stage in STAGES}
    errors = []
    for i, row in enumerate(rows):
        left = cv2.imread(str(root / row["left_path"]))
        right = cv2.imread(str(root / row["right_path"]))
        if left is None or right is None:
            raise DatasetError(f"{root}: unreadable image of sample {row['sample_id']}")
        try:
            estimate = estimator.estimate(left, right)
        except NoReceiverError:
            continue
        if i == 0:
            continue  # warm-up: first-call costs (allocation, thread pools)
        for stage in STAGES:
            timings[stage].append(estimate.timings_ms[stage])
        errors.append(np.linalg.norm(estimate.position - [row["x"], row["y"], row["z"]]))
    resolution = f"{rig.width}x{rig.height}"
    # The dataset's name in every record: two datasets at one resolution must not collide.
    dataset = card.get("name", root.name)
    records = []
    for stage in STAGES:
        values = np.asarray(timings[stage])
        if len(values) == 0:
            continue
        name = stage.removesuffix("_ms")
        records.append(
            record(f"classical_{name}_median_ms_{dataset}_{resolution}", np.median(values), "ms")
        )
        records.append(
            record(
                f"classical_{name}_p95_ms_{dataset}_{resolution}", np.percentile(values, 95), "ms"
            )
        )
    if errors:
        rmse = float(np.sqrt(np.mean(np.square(errors))))
        name = f"classical_rmse_m_{dataset}_{resolution}"
        records.append(record(name, rmse, "m"))
    return records


def hybrid_predictor(
    estimator, checkpoint: Path | None, onnx_folder: Path, card: dict,
    trust_sigma_m: float | None = None,
):  # fmt: skip
    """The live hybrid with the key-point network in onnxruntime at one thread (the faster
    runtime on both images here: docs/keypoints.md), exported into ``onnx_folder``; its
    key points flag a fit turned beyond the dataset's rotation noise, as its predictions do."""
    import torch

    from stereo_lightning.inference.export import export_onnx
    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor
    from stereo_lightning.inference.pair import KeypointPairPredictor, OnnxKeypointRunner
    from stereo_lightning.keypoints.landmarks import template
    from stereo_lightning.models.keypoint import KeypointNet

    rig = estimator.rig
    if checkpoint is None:
        torch.manual_seed(0)
        network = KeypointNet(len(template("a10")[1]), (3, rig.height, rig.width))
    else:
        from stereo_lightning.models.registry import load_model

        network = load_model(checkpoint)
    runner = OnnxKeypointRunner(export_onnx(network, onnx_folder / "keypoints.onnx"), threads=1)
    noise = ((card.get("config") or {}).get("sampling") or {}).get("rotation_noise_deg")
    learned = KeypointPairPredictor(network, rig, "a10", run_network=runner,
                                    max_attitude_deg=noise)  # fmt: skip
    return HybridPairPredictor(learned, estimator, trust_sigma_m=trust_sigma_m)


# onnxruntime's and the thread pool's first calls are slow: this many pairs are not counted.
HYBRID_WARMUP = 5


def hybrid_record(
    name: str,
    value: float,
    weights: str,
    trust_sigma_m: float | None,
    window_margin_m: float | None,
) -> dict:
    """A hybrid timing: fp32 (the key-point network's precision here), with which weights,
    which trust bound (None: every vouched-for start trusted) and which search window's
    margin (None: SGBM on the whole image, beside the network)."""
    return {**record(name, value, "ms", precision="fp32"), "weights": weights,
            "trust_sigma_m": trust_sigma_m, "window_margin_m": window_margin_m}  # fmt: skip


def bench_hybrid(
    root: Path,
    pairs: int,
    checkpoint: Path | None,
    trust_sigma_m: float | None = None,
    window_margin_m: float | None = None,
) -> tuple[list[dict], list]:
    import torch

    # One core for the network, the other for SGBM beside it (OpenCV's own threads would
    # take the network's core: 56 against 61 ms a pair, measured on the AMD EPYC). Windowed,
    # SGBM follows the network and has both cores.
    torch.set_num_threads(1)
    cv2.setNumThreads(1 if window_margin_m is None else 2)
    card = Dataset(root).card()
    table = read_manifest(root)
    rows = table.to_pylist()
    # A trained network is timed on pairs it did not learn from (its start sets ICP's work).
    rows = ([r for r in rows if r.get("split") == "test"] or rows)[: pairs + HYBRID_WARMUP]
    all_x = table.column("x").to_numpy()
    estimator, _ = build_estimator(root, card, all_x, window_margin_m=window_margin_m)
    folder = tempfile.TemporaryDirectory()
    hybrid = hybrid_predictor(estimator, checkpoint, Path(folder.name), card, trust_sigma_m)
    parts = {part: [] for part in ("learned_ms", "sensing_ms", "fit_ms", "total_ms")}
    for i, row in enumerate(rows):
        left = cv2.imread(str(root / row["left_path"]))[:, :, ::-1].copy()  # RGB, as trained
        right = cv2.imread(str(root / row["right_path"]))[:, :, ::-1].copy()
        found = hybrid(left, right)
        if i < HYBRID_WARMUP:
            continue
        for part, value in found["timings_ms"].items():
            parts.setdefault(part, []).append(value)
    folder.cleanup()
    cv2.setNumThreads(-1)  # OpenCV's default again, for whatever is timed next
    rig = estimator.rig
    dataset, resolution = card.get("name", root.name), f"{rig.width}x{rig.height}"
    weights = "random" if checkpoint is None else str(checkpoint)
    records = []
    for part, values in parts.items():
        name = part.removesuffix("_ms")
        for stat, value in (("median", np.median(values)), ("p95", np.percentile(values, 95))):
            records.append(
                hybrid_record(
                    f"hybrid_{name}_{stat}_ms_{dataset}_{resolution}",
                    value,
                    weights,
                    trust_sigma_m,
                    window_margin_m,
                )
            )
    return records, parts["total_ms"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folders")
    parser.add_argument("--pairs", type=int, default=20, help="timed pairs per dataset")
    parser.add_argument("--out", type=Path, help="merge the records into this JSON list")
    parser.add_argument("--hybrid", action="store_true", help="time the live hybrid too")
    parser.add_argument("--keypoint-checkpoint", type=Path, help="the hybrid's trained network")
    parser.add_argument(
        "--trust-from", type=Path,
        help="the key points' predictions with their clean validation rows: trust a start "
        "only within their σ bound (classical.hybrid.trust_bound)",
    )  # fmt: skip
    parser.add_argument(
        "--window-margin-m", type=float,
        help="the hybrid's SGBM matches only the box a trusted start's receiver covers, "
        "grown by this many metres, after the network (default: the whole image, beside it)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.window_margin_m is not None and args.window_margin_m < 0:
        print("error: --window-margin-m must be at least 0", file=sys.stderr)
        return 2
    if args.pairs < 1:
        print("error: --pairs must be at least 1", file=sys.stderr)
        return 2
    try:
        bound = None
        if args.trust_from is not None:
            from stereo_lightning.classical.hybrid import trust_bound

            if not args.trust_from.is_file():
                raise ValueError(f"--trust-from {args.trust_from}: no such predictions file")
            bound = trust_bound(args.trust_from)
            if bound is None:
                raise ValueError(
                    f"--trust-from {args.trust_from}: no σ, no low_confidence "
                    "flags or no validation rows to bound the trust with"
                )
        records = [r for root in args.data for r in bench_dataset(root, args.pairs)]
        if args.hybrid:
            totals = []
            for root in args.data:
                found, total = bench_hybrid(
                    root, args.pairs, args.keypoint_checkpoint, bound, args.window_margin_m
                )
                records += found
                totals += total
            weights = (
                "random" if args.keypoint_checkpoint is None else str(args.keypoint_checkpoint)
            )
            records.append(
                hybrid_record(
                    "latency_hybrid_pair_ms",
                    np.median(totals),
                    weights,
                    bound,
                    args.window_margin_m,
                )
            )
    except (DatasetError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    emit(records, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

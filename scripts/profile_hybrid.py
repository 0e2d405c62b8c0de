"""Where one live pair's milliseconds go: the estimator's whole path, stage by stage.

    .venv/bin/python scripts/profile_hybrid.py --data DIR [--weights W.npz | --checkpoint C.ckpt]
        [--pairs 40] [--finish sgbm-icp|none] [--search-every-untrusted] [--out benchmarks.json]

Runs ``Estimator.estimate`` (stereo_lightning.estimator: the key-point network in onnxruntime
on one thread, its geometry, then SGBM in the trusted start's window, the sensed cloud and ICP
from the start; the hybrid's rule) on the ``--split`` pairs of --data at its own resolution,
then the tracker's update with the answer (estimator.stream), and times each stage as the
estimator reports it: ``preprocess`` (both images to the network's input), ``network``,
``geometry`` (decoding, triangulation, consensus, the template fit), ``sgbm``, ``cloud``,
``fit`` (ICP and the rule), ``track`` (the Kalman update) and ``total`` (the pair's wall
clock, the update included).

An untrusted start is refined first and searched only where that fit flags itself, as the
live estimator does (``--search-every-untrusted``: every one, as the batch hybrid does).

A pair set's pairs are each their own track (SGBM after the network). A sequence set's frames
are tracked over each sequence: from its second frame the track's prediction windows SGBM, which
then runs beside the network on the other core.

The weights are the shipped ones by default; ``--checkpoint`` takes a key-point run's checkpoint
instead (uncalibrated: no σ temperature, no ICP bias), read as data. The first pairs are warm-up
and not counted. Records (stereo_lightning.machine.benchrecord), ``<W>`` the image width:

- ``latency_hybrid_pair_<W>_{median,p95}_ms`` (a pair set) and
  ``latency_hybrid_stream_<W>_{median,p95}_ms`` (a sequence set): the whole path, the update
  included;
- ``hybrid_<pair|stream>_<stage>_{median,p95}_ms_<W>x<H>`` per stage;
- ``hybrid_<pair|stream>_{median,rmse}_m_<W>x<H>``: the per-pair answers' position error, so
  that a speed-up that costs accuracy shows beside it; ``…_row_step_median_…`` and
  ``…_sensed_ahead_fraction_…`` (the frames whose SGBM ran beside the network).

Run it on an otherwise idle machine: other processes on the cores inflate every p95.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as bench_latency.py, before torch loads

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.dataset import Dataset, DatasetError  # noqa: E402
from stereo_lightning.errors import InputError  # noqa: E402
from stereo_lightning.machine.benchrecord import emit, record  # noqa: E402

WARMUP = 5  # onnxruntime's and the thread pool's first calls
STAGES = ("preprocess", "network", "geometry", "sgbm", "cloud", "fit", "track", "total")


def weights_from_checkpoint(checkpoint: Path, card: dict, folder: Path) -> Path:
    """An uncalibrated weights file of a key-point run's checkpoint, for profiling it."""
    from stereo_lightning.estimator.weights import uncalibrated_weights

    return uncalibrated_weights(checkpoint, card, folder / "profiled.npz")


def pairs_of(data: Dataset, split: str, count: int) -> list[dict]:
    """The first ``count`` pairs (after the warm-up) of ``split``; of a sequence set, whole
    sequences in frame order."""
    columns = ["sample_id", "split", "left_path", "right_path", "x", "y", "z"]
    sequences = data.card().get("kind") == "sequence"
    if sequences:
        columns += ["sequence_id", "frame_index", "time"]
    rows = [r for r in data.manifest(columns).to_pylist() if split in ("all", r["split"])]
    if sequences:
        rows.sort(key=lambda r: (r["sequence_id"], r["frame_index"]))
    return rows[: count + WARMUP]


def profile(estimator, data: Dataset, rows: list[dict]) -> dict[str, list]:
    """Each stage's milliseconds per counted pair, with its position error (the pair's own
    answer), SGBM's row step and whether SGBM ran ahead. Each pair of a pair set is its own
    track; a sequence's frames are one (the prediction windows SGBM from its second frame)."""
    from stereo_lightning.estimator.cli import dataset_rgb
    from stereo_lightning.estimator.stream import StreamEstimator

    stream = StreamEstimator(estimator)
    found: dict[str, list] = {stage: [] for stage in STAGES}
    found |= {"error_m": [], "row_step": [], "ahead": []}
    for i, row in enumerate(rows):
        previous = rows[i - 1] if i else None
        if previous is None or "time" not in row or row["sequence_id"] != previous["sequence_id"]:
            stream.reset()
        left, right = dataset_rgb(data, row["left_path"]), dataset_rgb(data, row["right_path"])
        answer = stream(left, right, float(row.get("time", 0.0)))
        if i < WARMUP:
            continue
        timings = answer["timings_ms"]
        for stage in STAGES[:-1]:
            found[stage].append(timings.get(f"{stage}_ms", 0.0))
        found["total"].append(timings["frame_ms"])
        truth = [row["x"], row["y"], row["z"]]
        found["error_m"].append(float(np.linalg.norm(np.asarray(answer["position"]) - truth)))
        found["row_step"].append(answer["sgbm_row_step"])
        found["ahead"].append(answer["sensed_ahead"])
    return found


def records_of(found: dict, size: tuple[int, int], tracked: bool, extra: dict) -> list[dict]:
    """``latency_hybrid_<pair|stream>_<W>_…`` and the per-stage and accuracy records."""
    width, height = size
    kind, resolution = ("stream" if tracked else "pair"), f"{width}x{height}"
    extra = {**extra, "pairs": len(found["total"])}
    records = []
    for stat, reduce in (("median", np.median), ("p95", lambda v: np.percentile(v, 95))):
        name = f"latency_hybrid_{kind}_{width}_{stat}_ms"
        records.append(record(name, reduce(found["total"]), "ms", precision="fp32"))
        for stage in STAGES:
            name = f"hybrid_{kind}_{stage}_{stat}_ms_{resolution}"
            records.append(record(name, reduce(found[stage]), "ms", precision="fp32"))
    errors = np.asarray(found["error_m"])
    records += [
        record(f"hybrid_{kind}_median_m_{resolution}", np.median(errors), "m"),
        record(f"hybrid_{kind}_rmse_m_{resolution}", np.sqrt(np.mean(errors**2)), "m"),
        record(f"hybrid_{kind}_row_step_median_{resolution}", np.median(found["row_step"]),
               "rows"),
        record(f"hybrid_{kind}_sensed_ahead_fraction_{resolution}", np.mean(found["ahead"]), "1"),
    ]  # fmt: skip
    return [{**r, **extra} for r in records]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="a pair set (its test split)")
    parser.add_argument("--weights", type=Path, help="estimator weights (default: the shipped)")
    parser.add_argument("--checkpoint", type=Path, help="a key-point run's checkpoint instead")
    parser.add_argument("--pairs", type=int, default=40, help="timed pairs")
    parser.add_argument(
        "--split", default="test", help="the pairs to time: a split, or all (a fresh set)"
    )
    parser.add_argument("--finish", choices=("sgbm-icp", "none"), default="sgbm-icp")
    parser.add_argument("--search-every-untrusted", action="store_true",
                        help="ICP's translation search for every untrusted start, as the batch "
                        "hybrid does (the live default: only where the start's fit flags "
                        "itself, estimator.LiveSettings)")  # fmt: skip
    parser.add_argument("--out", type=Path, help="merge the records into this JSON list")
    args = parser.parse_args(argv)
    from stereo_lightning.estimator import Estimator

    try:
        if args.pairs < 1:
            raise InputError("--pairs must be at least 1")
        if args.weights is not None and args.checkpoint is not None:
            raise InputError("give --weights or --checkpoint, not both")
        data = Dataset(args.data)
        card = data.card()
        with tempfile.TemporaryDirectory() as folder:
            weights = args.weights
            if args.checkpoint is not None:
                weights = weights_from_checkpoint(args.checkpoint, card, Path(folder))
            estimator = Estimator.load(weights, card, args.finish)
        if args.search_every_untrusted and estimator.hybrid is not None:
            estimator.hybrid.search_when_flagged = False
        rows = pairs_of(data, args.split, args.pairs)
        if len(rows) <= WARMUP:
            raise InputError(f"--data {args.data}: fewer than {WARMUP + 1} {args.split} pairs")
        found = profile(estimator, data, rows)
    except (InputError, DatasetError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    rig, tracked = data.rig(), card.get("kind") == "sequence"
    extra = {
        "finish": args.finish,
        "weights": str(args.checkpoint or args.weights or "shipped"),
        "untrusted_search": "every" if args.search_every_untrusted else "when-flagged",
    }
    records = records_of(found, (rig.width, rig.height), tracked, extra)
    for stage in STAGES:
        values = found[stage]
        print(f"{stage:>10}: median {np.median(values):6.1f} ms, p95 "
              f"{np.percentile(values, 95):6.1f} ms")  # fmt: skip
    print(f"{'error':>10}: median {100 * np.median(found['error_m']):.1f} cm over "
          f"{len(found['error_m'])} pairs; SGBM beside the network on "
          f"{100 * np.mean(found['ahead']):.0f} %")  # fmt: skip
    records.append(record("profile_hybrid_load_average_1min", os.getloadavg()[0], "runnable"))
    emit(records, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

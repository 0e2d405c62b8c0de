"""A few test trajectories: each frame's estimate, the causal track and the smoother, against
the truth, with their ±σ.

    .venv/bin/python scripts/track_figure.py --data datasets/rnn-12-50-medium \\
        --predictions <every frame's estimates, with σ> [--sequences 4] [--split test] \\
        [--out docs/images/tracks.png] [--sigma-scale X Y Z]

``--predictions``: a model's estimates of every frame (``make keypoints --sequences`` writes
the key points' and the hybrid's as ``…-every-frame.parquet``; ``stereo-lightning estimate
--sequence`` writes ``…-frames.parquet``). The sequences drawn are spread over the range of
their last frame (the nearest, the farthest and evenly between), one row each; each column is
one axis's error (estimate − truth, cm) against time: the frames' own answers with their σ as
bars, the causal filter (``tracking.kalman.track``, what a controller would read) as a line
with its ±σ band, the offline smoother dashed. Errors are drawn rather than positions: at 12 to
50 m a centimetre does not show on a position axis.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.dataset import Dataset, DatasetError  # noqa: E402
from stereo_lightning.errors import InputError  # noqa: E402

AXES = ("x", "y", "z")


def spread_over_range(last_range: dict[int, float], count: int) -> list[int]:
    """``count`` sequence ids at evenly spaced ranks of their last frame's range."""
    ordered = sorted(last_range, key=lambda s: (last_range[s], s))
    ranks = np.linspace(0, len(ordered) - 1, min(count, len(ordered))).round().astype(int)
    return [ordered[r] for r in dict.fromkeys(ranks.tolist())]


def trajectories(
    data: Dataset, predictions: Path, split: str, count: int, sigma_scale=None
) -> list[dict]:
    """Per drawn sequence: its frames' times, truth, per-frame estimate and σ (times
    ``sigma_scale`` per axis, where given, before the track fuses it), and the filter's and
    the smoother's estimates and σ (all (F, 3) in metres)."""
    from stereo_lightning.evaluation.predictions import read_predictions
    from stereo_lightning.tracking.cli import tracked_table
    from stereo_lightning.tracking.kalman import MotionModel

    frames = read_predictions(predictions, "frames")
    if frames.sigma is None:
        raise InputError(f"--predictions {predictions}: no σ columns to draw bars from")
    manifest = data.manifest(["sample_id", "sequence_id", "time", "split"]).to_pylist()
    row_of = {int(s): i for i, s in enumerate(frames.sample_ids.tolist())}
    chosen = [r for r in manifest if r["sample_id"] in row_of and split in ("all", r["split"])]
    if not chosen:
        raise InputError(f"--predictions {predictions}: no frame of the {split} split")
    by_sequence: dict[int, list[dict]] = {}
    for row in chosen:
        by_sequence.setdefault(row["sequence_id"], []).append(row)
    last_range = {s: frames.true[row_of[max(rows, key=lambda r: r["time"])["sample_id"]]][0]
                  for s, rows in by_sequence.items()}  # fmt: skip
    tracks = {}
    for smoothed in (False, True):
        table = tracked_table(data, predictions, MotionModel(), smoothed, all_frames=True,
                              sigma_scale=sigma_scale)  # fmt: skip
        ids = table.column("sample_id").to_numpy()
        values = np.stack([table.column(f"{a}_pred").to_numpy() for a in AXES], axis=1)
        sigma = np.stack([table.column(f"sigma_{a}_m").to_numpy() for a in AXES], axis=1)
        tracks[smoothed] = {int(i): (v, s) for i, v, s in zip(ids, values, sigma, strict=True)}
    drawn = []
    for sequence in spread_over_range(last_range, count):
        rows = sorted(by_sequence[sequence], key=lambda r: r["time"])
        index = [row_of[r["sample_id"]] for r in rows]
        ids = [r["sample_id"] for r in rows]
        drawn.append({
            "sequence": sequence,
            "time": np.array([r["time"] for r in rows]),
            "truth": frames.true[index],
            "frames": frames.predicted[index],
            "frames_sigma": frames.sigma[index] * np.asarray(sigma_scale or 1.0),
            "tracked": np.array([tracks[False][i][0] for i in ids]),
            "tracked_sigma": np.array([tracks[False][i][1] for i in ids]),
            "smoothed": np.array([tracks[True][i][0] for i in ids]),
        })  # fmt: skip
    return drawn


def draw(drawn: list[dict], title: str, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(drawn), 3, figsize=(11, 2.4 * len(drawn) + 0.6),
                                squeeze=False, sharex="row")  # fmt: skip
    for row, found in zip(axes, drawn, strict=True):
        time, truth = found["time"], found["truth"]
        for k, axis in enumerate(row):
            frames = 100 * (found["frames"][:, k] - truth[:, k])
            tracked = 100 * (found["tracked"][:, k] - truth[:, k])
            band = 100 * found["tracked_sigma"][:, k]
            axis.axhline(0.0, color="black", linewidth=0.8)
            axis.fill_between(time, tracked - band, tracked + band, color="tab:blue", alpha=0.2)
            axis.plot(time, tracked, color="tab:blue", label="tracked (causal) ±σ")
            axis.plot(time, 100 * (found["smoothed"][:, k] - truth[:, k]), "--",
                      color="tab:green", label="smoothed")  # fmt: skip
            bars = 100 * found["frames_sigma"][:, k]
            axis.errorbar(time, frames, yerr=bars, fmt="o", color="tab:orange", markersize=4,
                          capsize=2, label="each frame ±σ")  # fmt: skip
            axis.set_ylabel(f"{AXES[k]} error (cm)")
            axis.grid(alpha=0.3)
        row[0].set_title(f"sequence {found['sequence']}: {truth[-1, 0]:.1f} m at its last frame",
                         loc="left", fontsize=9)  # fmt: skip
    for axis in axes[-1]:
        axis.set_xlabel("time (s)")
    axes[0][2].legend(loc="best", fontsize=8)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="the sequence set")
    parser.add_argument("--predictions", type=Path, required=True, help="every frame's estimates")
    parser.add_argument("--sequences", type=int, default=4, help="how many to draw")
    parser.add_argument("--split", default="test")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "tracks.png")
    parser.add_argument("--sigma-scale", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        help="each frame's σ times these, as `track --sigma-scale` (e.g. the "
                        "per-axis temperature fitted on validation)")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        if args.sequences < 1:
            raise InputError("--sequences must be at least 1")
        if args.out.suffix != ".png":
            raise InputError(f"--out {args.out}: give a .png file")
        data = Dataset(args.data)
        if args.sigma_scale is not None and min(args.sigma_scale) <= 0:
            raise InputError("--sigma-scale must be positive")
        drawn = trajectories(data, args.predictions, args.split, args.sequences,
                             args.sigma_scale)  # fmt: skip
        title = f"{data.card().get('name', args.data.name)}: {args.predictions.stem}"
        print(f"wrote {draw(drawn, title, args.out)}")
    except (InputError, DatasetError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What rectifying a drifted pair costs SGBM + ICP, apart from the drift it corrects.

Told a drifted pair's true rig, SGBM + ICP warps the right image back to the nominal orientation
(``rig_correction``) and loses about half its precision on the reproduction's test poses,
however small the drift. Five conditions of the same poses separate the causes:

- ``clean``: the clean render, whose cameras are rectified by construction (every scene point
  lands on the same image row in both views, sampled at the same row phase);
- ``clean, resampled there and back``: its right image warped to each pair's drifted
  orientation and back, two interpolations on its own pixel grid: what the interpolation alone
  costs;
- ``drifted, told the true rig``: the drifted render warped back once, from pixels sampled on
  another grid;
- ``drifted, told the turn only``: the same with the baseline left nominal: what the baseline
  part of the correction is worth;
- ``drifted, nominal rig``: what a system that knows only its nominal calibration gets.

``--prefilter-sigma`` blurs both images of every condition alike before SGBM (a Gaussian of
that many pixels): whether a low-pass after the render can stand in for the optics' before it.

The drifted render must be of the clean set's poses (``render.only_split`` of the same config
with ``camera.right_error``). ``make rectification-cost`` writes report.json and report.md;
docs/robustness.md ("What rectification costs") has what they showed: aliasing, mostly.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from pathlib import Path

import numpy as np

from stereo_lightning.classical.cli import build_estimator, fallback_position, read_dataset_image
from stereo_lightning.classical.pipeline import NoReceiverError
from stereo_lightning.classical.rig_correction import from_nominal_orientation
from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset
from stereo_lightning.errors import InputError, OneLineParser, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS as RIG_ERROR_COLUMNS
from stereo_lightning.studio.rig_error import RightCameraError

CONDITIONS = (
    "clean",
    "clean, resampled there and back",
    "drifted, told the true rig",
    "drifted, told the turn only",
    "drifted, nominal rig",
)
# The render's positions are written to the manifest in full; another plan's differ by metres.
SAME_POSE_M = 1e-6


def paired_rows(
    clean: Dataset,
    clean_rows: list[dict],
    drifted: Dataset,
    split: str,
    limit: int | None,
    only: set[int] | None = None,
):
    """(clean row, drifted row) of the split's first ``limit`` clean pairs (of those whose ids
    are in ``only``, where given), refusing a drifted set that is not a drifted render of the
    same poses."""
    card, other = clean.card(), drifted.card()
    if not other.get("calibration_error", {}).get("enabled"):
        raise InputError(f"--drifted {drifted.root}: its card records no calibration error")
    if other.get("seed") != card.get("seed") or other.get("name") == card.get("name"):
        raise InputError(
            f"--drifted {drifted.root}: not a re-render of {clean.root}'s poses "
            f"(seed {other.get('seed')} against {card.get('seed')}, or the same set)"
        )
    rows = [r for r in clean_rows if r["split"] == split]
    rows = [r for r in rows if only is None or r["sample_id"] in only][:limit]
    if not rows:
        raise InputError(f"--data {clean.root}: split {split!r} is empty")
    by_id = {r["sample_id"]: r for r in drifted.manifest().to_pylist()}
    pairs = []
    for row in rows:
        twin = by_id.get(row["sample_id"])
        if twin is None:
            raise InputError(f"--drifted {drifted.root}: no sample {row['sample_id']}")
        moved = max(abs(row[a] - twin[a]) for a in "xyz")
        if moved > SAME_POSE_M:
            raise InputError(
                f"--drifted {drifted.root}: sample {row['sample_id']} is {moved:.3f} m from "
                "the clean set's: another plan's poses"
            )
        pairs.append((row, twin))
    return pairs


def pair_images(clean: Dataset, drifted: Dataset, row: dict, twin: dict, rig):
    """Each condition's (left, right, rig error the estimator is told) for one pose."""
    error = RightCameraError.from_values(twin[c] for c in RIG_ERROR_COLUMNS)
    turn = RightCameraError(error.roll_deg, error.pitch_deg, error.yaw_deg, 1.0)
    left, right = (read_dataset_image(clean, row[k]) for k in ("left_path", "right_path"))
    drifted_left, drifted_right = (
        read_dataset_image(drifted, twin[k]) for k in ("left_path", "right_path")
    )
    return error, {
        "clean": (left, right, None),
        "clean, resampled there and back": (left, from_nominal_orientation(rig, turn, right), turn),
        "drifted, told the true rig": (drifted_left, drifted_right, error),
        "drifted, told the turn only": (drifted_left, drifted_right, turn),
        "drifted, nominal rig": (drifted_left, drifted_right, None),
    }


def scores(errors_m: np.ndarray) -> dict:
    cm = 100 * np.asarray(errors_m)
    return {"rmse_cm": float(np.sqrt(np.mean(cm**2))), "median_cm": float(np.median(cm)),
            "p95_cm": float(np.percentile(cm, 95))}  # fmt: skip


def by_drift_tercile(drift_deg: np.ndarray, errors: dict[str, np.ndarray]) -> list[dict]:
    """The clean and told medians in each third of the pairs by their turn's size: a cost that
    came from the drift would grow with it."""
    edges = np.quantile(drift_deg, [0, 1 / 3, 2 / 3, 1])
    third = np.digitize(drift_deg, edges[1:-1], right=True)  # each pair in exactly one
    rows = []
    for k, (low, high) in enumerate(itertools.pairwise(edges)):
        kept = third == k
        rows.append({"drift_deg": [float(low), float(high)], "pairs": int(kept.sum()),
                     **{name: float(100 * np.median(errors[name][kept]))
                        for name in ("clean", "drifted, told the true rig")}})  # fmt: skip
    return rows


def prefiltered(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """``image`` under a Gaussian blur of ``sigma_px`` (0: as it is)."""
    import cv2

    return image if sigma_px == 0 else cv2.GaussianBlur(image, (0, 0), sigma_px)


def measure(
    data: Path, drifted: Path, split: str, limit: int | None, only_pairs_of: Path | None = None,
    prefilter_sigma_px: float = 0.0,
) -> dict:  # fmt: skip
    clean, other = Dataset(data), Dataset(drifted)
    only = None
    if only_pairs_of is not None:
        only = set(Dataset(only_pairs_of).manifest(["sample_id"])["sample_id"].to_pylist())
    table = clean.manifest()
    pairs = paired_rows(clean, table.to_pylist(), other, split, limit, only)
    all_x = table.column("x").to_numpy()
    estimator, _ = build_estimator(data, clean.card(), all_x)
    fallback = fallback_position(all_x)
    errors = {name: np.empty(len(pairs)) for name in CONDITIONS}
    failed = dict.fromkeys(CONDITIONS, 0)
    drift = np.empty(len(pairs))
    for i, (row, twin) in enumerate(pairs):
        error, conditions = pair_images(clean, other, row, twin, estimator.rig)
        drift[i] = np.linalg.norm([error.roll_deg, error.pitch_deg, error.yaw_deg])
        truth = np.array([row["x"], row["y"], row["z"]])
        for name, (left, right, told) in conditions.items():
            left, right = (prefiltered(v, prefilter_sigma_px) for v in (left, right))
            try:
                position = estimator.estimate(left, right, told).position
            except NoReceiverError:
                position, failed[name] = fallback, failed[name] + 1
            errors[name][i] = np.linalg.norm(position - truth)
    return {
        "data": str(data), "drifted": str(drifted), "split": split, "pairs": len(pairs),
        "only_pairs_of": None if only_pairs_of is None else str(only_pairs_of),
        "prefilter_sigma_px": prefilter_sigma_px,
        "conditions": {n: {**scores(errors[n]), "failed": failed[n]} for n in CONDITIONS},
        "by_drift_tercile": by_drift_tercile(drift, errors),
    }  # fmt: skip


def markdown(report: dict) -> str:
    lines = [
        f"# What rectification costs SGBM + ICP: {report['pairs']} {report['split']} pairs",
        "",
        f"Clean `{report['data']}`, drifted `{report['drifted']}`"
        + (f", the pairs `{report['only_pairs_of']}` holds" if report["only_pairs_of"] else "")
        + (
            f", both images blurred by σ {report['prefilter_sigma_px']:g} px"
            if report.get("prefilter_sigma_px")
            else ""
        )
        + " (stereo_lightning/classical/rectification_cost.py).",
        "",
        "| condition | RMSE cm | median cm | p95 cm | no cloud |",
        "|---|---|---|---|---|",
    ]
    for name, s in report["conditions"].items():
        lines.append(f"| {name} | {s['rmse_cm']:.1f} | {s['median_cm']:.1f} | "
                     f"{s['p95_cm']:.1f} | {s['failed']} |")  # fmt: skip
    lines += [
        "",
        "Median cm by the size of the pair's turn (‖roll, pitch, yaw‖):",
        "",
        "| turn ° | pairs | clean | drifted, told the true rig |",
        "|---|---|---|---|",
    ]
    for t in report["by_drift_tercile"]:
        low, high = t["drift_deg"]
        lines.append(f"| {low:.2f}–{high:.2f} | {t['pairs']} | {t['clean']:.1f} | "
                     f"{t['drifted, told the true rig']:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def write(report: dict, out: Path) -> None:
    """report.json and report.md, each through a temporary name: a killed run keeps the last."""
    out.mkdir(parents=True, exist_ok=True)
    for name, text in (("report.json", json.dumps(report, indent=2) + "\n"),
                       ("report.md", markdown(report))):  # fmt: skip
        tmp = out / f".{name}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / name)


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=program("python -m stereo_lightning.classical.rectification_cost"),
        description="SGBM + ICP on clean, resampled and drifted renders of the same poses.",
    )
    p.add_argument("--data", type=Path, required=True, help="the clean dataset")
    p.add_argument("--drifted", type=Path, required=True,
                   help="a render of its poses with camera.right_error")  # fmt: skip
    p.add_argument("--split", default="test")
    p.add_argument("--limit", type=int, default=100, help="the split's first N pairs")
    p.add_argument(
        "--only-pairs-of",
        type=Path,
        help="score only the pairs this dataset holds (a shard rendered otherwise)",
    )
    p.add_argument(
        "--prefilter-sigma",
        type=float,
        default=0.0,
        help="blur both images of every condition by a Gaussian of this many pixels first",
    )
    p.add_argument("--out", type=Path, default=Path("reports/rectification-cost"))
    return p


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    refuse_destructive_output(args.out, [args.data, args.drifted], folder=True)
    if args.limit < 1:
        raise InputError(f"--limit must be at least 1, got {args.limit}")
    if not args.prefilter_sigma >= 0:
        raise InputError(f"--prefilter-sigma must be at least 0 px, got {args.prefilter_sigma}")
    report = measure(args.data, args.drifted, args.split, args.limit, args.only_pairs_of,
                     args.prefilter_sigma)  # fmt: skip
    write(report, args.out)
    print(markdown(report), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

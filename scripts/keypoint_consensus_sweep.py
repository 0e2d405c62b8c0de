"""How the key points' consensus threshold moves the whole estimator, on one split.

    .venv/bin/python scripts/keypoint_consensus_sweep.py --ckpt runs/…/best_….ckpt \\
        --data datasets/<set> [--split val] [--sigmas 1.5 2 3 4]

The network runs once on every pair of the split (``inference.detections``); the geometry
(``keypoints.estimator.KeypointGeometry``, the training task's own, through the set's nominal
rig and with its rotation noise as the flag's limit) then fits the detections with no
consensus and with each threshold of ``--sigmas`` (``geometry.consensus``; the unturned
retry of a fit turned beyond the rotation noise is on in every line). One line each:
RMSE, median and p95 of the position error, errors above 2 m (and those not flagged), the
flagged pairs, the attitude's geodesic RMSE and, on a set that mixes receiver families, each
family's RMSE / median. ``CONSENSUS_SIGMAS`` was chosen with it on the validation splits
(docs/keypoints.md, "The consensus").
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from scripts.landmark_args import SplitToFit, check_checkpoint, landmark_parser  # noqa: E402
from stereo_lightning.errors import InputError  # noqa: E402

GROSS_M = 2.0


def scores(found: dict, rows: list[dict], families: list[str] | None) -> dict:
    """The figures of one fit of every pair (``KeypointGeometry.fit_detections``'s answer)."""
    from stereo_lightning.rotations import euler_to_matrix, geodesic_deg

    truth = np.array([[row["x"], row["y"], row["z"]] for row in rows])
    attitude = np.array([[row["roll"], row["pitch"], row["yaw"]] for row in rows])
    error = np.linalg.norm(found["position"] - truth, axis=1)
    turn = geodesic_deg(euler_to_matrix(found["attitude"]), euler_to_matrix(attitude))
    flagged = np.asarray(found["low_confidence"], dtype=bool)
    result = {
        "rmse_m": float(np.sqrt(np.mean(error**2))),
        "median_m": float(np.median(error)),
        "p95_m": float(np.percentile(error, 95)),
        "gross": int(np.sum(error > GROSS_M)),
        "gross_unflagged": int(np.sum((error > GROSS_M) & ~flagged)),
        "flagged": int(flagged.sum()),
        "attitude_rmse_deg": float(np.sqrt(np.mean(turn**2))),
    }
    if families is not None and len(set(families)) > 1:
        of = np.asarray(families)
        result["families"] = {}
        for name in sorted(set(families)):
            mine = error[of == name]
            result["families"][name] = (float(np.sqrt(np.mean(mine**2))), float(np.median(mine)))
    return result


def line(label: str, result: dict) -> str:
    text = (
        f"{label}: RMSE {100 * result['rmse_m']:.1f} cm, median {100 * result['median_m']:.1f}, "
        f"p95 {100 * result['p95_m']:.1f}, > {GROSS_M:g} m {result['gross']} "
        f"({result['gross_unflagged']} not flagged), flagged {result['flagged']}, attitude "
        f"{result['attitude_rmse_deg']:.2f}°"
    )
    if "families" in result:
        text += "; " + ", ".join(
            f"{name} {100 * rmse:.1f} / {100 * median:.1f}"
            for name, (rmse, median) in result["families"].items()
        )
    return text


def main(argv: list[str] | None = None) -> int:
    parser = landmark_parser(__doc__, "the set to fit", "val", "the split to fit (default: val)")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[1.5, 2.0, 3.0, 4.0],
                        help="consensus thresholds to try, in σ of each detection")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        check_checkpoint(args.ckpt)
        if any(value <= 0 for value in args.sigmas):
            raise InputError(f"--sigmas {args.sigmas}: every threshold must be above 0")
        split = SplitToFit(args)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(split.heading)
    for sigmas in (None, *args.sigmas):
        fitted = split.fit(consensus_sigmas=sigmas)
        label = "no consensus" if sigmas is None else f"consensus at {sigmas:g} σ"
        print("  " + line(label, scores(fitted, split.rows, split.families)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where SGBM + ICP's systematic position error comes from: ICP started at the true pose.

    .venv/bin/python scripts/icp_bias_sources.py --data datasets/X [--pairs 40] [--split test]

For each of the first ``--pairs`` pairs of the split (every row with ``--split all``; of each
receiver family's, one summary each, in a set that mixes them) ICP is
started at the pose the manifest records, so that no search or learned start is involved, on
two clouds: SGBM's sensed cloud (the classical pipeline's own), and, where the set was
rendered with a depth pass (``render.depth: true``), the left depth map back-projected (the
rendered geometry itself, no matching). Printed per cloud: the slope of the lateral error
against the lateral offset and of the vertical error against the vertical offset (cm per
metre; a lateral scale shows as a slope), the mean depth error, over the fits that stayed
within 20 cm of the truth (how many did is printed too), and the median signed distance of
the cloud's points from the receiver's model surface along its outward normal (negative:
inside). docs/keypoints.md ("Where it comes from") reads these.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.classical.cli import build_estimator, read_image  # noqa: E402
from stereo_lightning.classical.icp import icp, visible  # noqa: E402
from stereo_lightning.classical.pipeline import NoReceiverError  # noqa: E402
from stereo_lightning.dataset import Dataset, DatasetError  # noqa: E402
from stereo_lightning.dataset.depth import read_depth  # noqa: E402
from stereo_lightning.rotations import ANGLES, euler_to_matrix  # noqa: E402
from stereo_lightning.studio.camera import LEFT  # noqa: E402

# A fit this far from the truth has left it (a wrong surface), not drifted by a bias.
STRAYED_M = 0.2
NEAR_SURFACE_M = 0.3  # points farther from the model are not of its surface
MAX_POINTS = 2000  # as the sensed cloud (CloudParams.max_points)


def depth_cloud(estimator, depth: np.ndarray, rng) -> np.ndarray:
    """The left depth map's pixels nearer than the cloud's far limit, off the boom."""
    keep = depth < estimator.cloud.far_m
    masks = estimator.boom_masks()
    if masks is not None:
        keep &= ~masks[0]
    rows, cols = np.nonzero(keep)
    pixels = np.stack([cols + 0.5, rows + 0.5], axis=1)
    points = estimator.rig.back_project(pixels, depth[rows, cols], LEFT)
    if len(points) > MAX_POINTS:
        points = points[rng.choice(len(points), MAX_POINTS, replace=False)]
    return points


def signed_distance(estimator, points, rotation, position) -> float:
    masks = estimator.boom_masks()
    seen = visible(estimator.model, rotation, position, estimator.viewpoint, estimator.rig,
                   masks=masks)  # fmt: skip
    surface = estimator.model.points[seen] @ rotation.T + position
    normals = estimator.model.normals[seen] @ rotation.T
    distance, index = cKDTree(surface).query(points)
    near = distance < NEAR_SURFACE_M
    offsets = points[near] - surface[index[near]]
    return float(np.median(np.einsum("ij,ij->i", offsets, normals[index[near]])))


def summary(name: str, truths: list, errors: list, distances: list) -> str:
    truths, errors = np.asarray(truths), np.asarray(errors)
    kept = np.linalg.norm(errors, axis=1) < STRAYED_M
    if kept.sum() < 3:
        return f"{name}: fewer than 3 fits stayed within {STRAYED_M} m of the truth"
    slope = [np.polyfit(truths[kept, a], errors[kept, a], 1)[0] for a in (1, 2)]
    return (
        f"{name}: {kept.sum()} of {len(kept)} fits within {100 * STRAYED_M:.0f} cm; lateral "
        f"{100 * slope[0]:+.2f} cm per m of y, vertical {100 * slope[1]:+.2f} cm per m of z, "
        f"depth {100 * errors[kept, 0].mean():+.1f} cm on average; surface "
        f"{100 * np.median(distances):+.2f} cm from the model's (median signed distance)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="a pair dataset")
    parser.add_argument("--pairs", type=int, default=40, help="pairs to fit")
    parser.add_argument("--split", default="test", help="a split's name, or all")
    args = parser.parse_args(argv)
    if args.pairs < 3:
        print("error: --pairs must be at least 3", file=sys.stderr)
        return 2
    try:
        data = Dataset(args.data)
        table = data.manifest()
        rows = [r for r in table.to_pylist() if args.split in ("all", r["split"])]
        if not rows:
            raise DatasetError(f"{args.data}: no rows in split {args.split!r}")
        all_x = table.column("x").to_numpy()
        families = sorted({row.get("receiver_family") or "" for row in rows})
        estimators = {f: build_estimator(args.data, data.card(), all_x, family=f or None)[0]
                      for f in families}  # fmt: skip
    except DatasetError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    with_depth = bool(rows[0].get("left_depth_path"))
    rng = np.random.default_rng(0)
    for family in families:
        family_rows = [r for r in rows if (r.get("receiver_family") or "") == family]
        if len(families) > 1:
            print(f"{family}:")
        measure(estimators[family], args.data, family_rows[: args.pairs], with_depth, rng)
    if not with_depth:
        print("(no depth pass in this set: render it with render.depth: true for that row)")
    return 0


def measure(estimator, root: Path, rows: list[dict], with_depth: bool, rng) -> None:
    """ICP from each row's true pose on its clouds; prints one summary line per cloud."""
    found = {"sensed": ([], [], []), "depth pass": ([], [], [])}
    for row in rows:
        rotation = euler_to_matrix(np.array([row[a] for a in ANGLES]))
        position = np.array([row["x"], row["y"], row["z"]])
        clouds = {}
        try:
            left, right = (read_image(root / row[k]) for k in ("left_path", "right_path"))
            clouds["sensed"] = estimator.sense(left, right).points
        except NoReceiverError:
            pass
        if with_depth:
            depth = read_depth(root / row["left_depth_path"])
            clouds["depth pass"] = depth_cloud(estimator, depth, rng)
        for name, points in clouds.items():
            fit = icp(points, estimator.model, position, viewpoint=estimator.viewpoint,
                      params=estimator.icp_params, rig=estimator.rig,
                      masks=estimator.boom_masks(), initial_rotation=rotation)  # fmt: skip
            truths, errors, distances = found[name]
            truths.append(position)
            errors.append(fit.translation - position)
            distances.append(signed_distance(estimator, points, rotation, position))
    for name, (truths, errors, distances) in found.items():
        if truths:
            print(summary(name, truths, errors, distances))


if __name__ == "__main__":
    sys.exit(main())

"""The README's picture: a test pair, the landmarks the network found in each image, and the
receiver's template drawn at the estimate (make estimate-figure).

    .venv/bin/python scripts/estimate_figure.py \\
        --data datasets/cnn-12-20-bg-rot-boom-medium-640-scored \\
        [--weights W] [--sample N] [--out docs/images/estimate.png]

The estimator is the shipped one (or ``--weights``) with the SGBM + ICP finish on ``--data``'s
rig; the pair is ``--sample`` of the test split (default: its first). Circles: the landmarks
the network detected (confidence above the geometry's threshold); crosses: the template's
landmarks projected at the estimated pose; the caption gives the estimate beside the truth.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def detected_landmarks(estimator, left: np.ndarray, right: np.ndarray):
    """The network's landmarks in each image, in the rig's pixels: (2, K, 2) and (2, K)."""
    import torch

    from stereo_lightning.keypoints.heatmaps import decode
    from stereo_lightning.models.keypoint import STRIDE
    from stereo_lightning.models.preprocessing import resize_area, to_chw_float

    learned = estimator.learned
    width, height = learned.size
    images = np.stack([to_chw_float(resize_area(i, height, width)) for i in (left, right)])
    heat, offsets = learned.run_network(images)
    pixels, confidence, _ = decode(torch.as_tensor(heat), torch.as_tensor(offsets), STRIDE)
    return pixels.double().numpy() * learned.geometry.scale, confidence.double().numpy()


def projected_template(estimator, found: dict) -> np.ndarray:
    """The template's landmarks at the estimated pose in both images: (2, K, 2)."""
    from stereo_lightning.rotations import euler_to_matrix

    geometry = estimator.learned.geometry
    world = geometry.body @ euler_to_matrix(found["attitude_deg"]).T + np.asarray(found["position"])
    return np.stack([geometry.rig.project(world, side)[0] for side in ("left", "right")])


def draw(path: Path, left, right, detected, confidence, projected, caption: str, threshold):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(12, 3.9), constrained_layout=True)
    for k, (axis, image, title) in enumerate(zip(axes, (left, right), ("left", "right"),
                                                 strict=True)):  # fmt: skip
        axis.imshow(image)
        seen = confidence[k] > threshold
        axis.scatter(*detected[k][seen].T, s=60, facecolors="none", edgecolors="#00e5ff",
                     linewidths=1.5, label="detected landmarks")  # fmt: skip
        axis.scatter(*projected[k].T, s=40, marker="x", color="#ff2d55", linewidths=1.5,
                     label="template at the estimate")  # fmt: skip
        # The image's own extent: a landmark the estimate puts outside it is not drawn.
        axis.set_xlim(0, image.shape[1])
        axis.set_ylim(image.shape[0], 0)
        axis.set_title(f"{title} image", fontsize=10)
        axis.set_axis_off()
    axes[0].legend(loc="lower left", fontsize=8, framealpha=0.8)
    figure.suptitle(caption, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--weights", type=Path)
    parser.add_argument("--sample", type=int, help="a test sample id (default: the first)")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "estimate.png")
    args = parser.parse_args()

    from stereo_lightning.dataset import Dataset
    from stereo_lightning.estimator import Estimator
    from stereo_lightning.estimator.cli import dataset_rgb

    data = Dataset(args.data)
    rows = [r for r in data.manifest().to_pylist() if r["split"] == "test"]
    row = next((r for r in rows if r["sample_id"] == args.sample), None) if args.sample else rows[0]
    if row is None:
        raise SystemExit(f"estimate-figure: no test sample {args.sample} in {args.data}")
    estimator = Estimator.load(args.weights, data.card())
    left, right = (dataset_rgb(data, row[k]) for k in ("left_path", "right_path"))
    found = estimator.estimate(left, right)
    detected, confidence = detected_landmarks(estimator, left, right)
    true = np.array([row["x"], row["y"], row["z"]])
    error = 100 * np.linalg.norm(np.asarray(found["position"]) - true)
    caption = (f"{data.card().get('name')} sample {row['sample_id']}: estimate "
               f"({', '.join(f'{v:.2f}' for v in found['position'])}) m, truth "
               f"({', '.join(f'{v:.2f}' for v in true)}) m, error {error:.1f} cm "
               f"({found['path']}, {found['timings_ms']['total_ms']:.0f} ms)")  # fmt: skip
    threshold = estimator.learned.geometry.min_confidence
    draw(args.out, left, right, detected, confidence, projected_template(estimator, found),
         caption, threshold)  # fmt: skip
    print(f"wrote {args.out}: {caption}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

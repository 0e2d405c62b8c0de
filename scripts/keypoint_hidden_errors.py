"""The key-point network's landmark errors, seen against hidden: does it know what it cannot see?

    .venv/bin/python scripts/keypoint_hidden_errors.py --ckpt runs/…/best_….ckpt \\
        --data datasets/<a set rendered with a depth pass> [--split test]

Each landmark of each image is labelled by the studio (keypoints/labels.py): visible (inside
the image, in front of the camera) and, where the set has a depth pass, hidden (something
nearer covers it: another part of the aircraft, the boom). The network is run on each pair at
its own input size; its decoded landmarks (heat-map peak, sub-pixel offset, confidence, σ from
the spread) are compared with the labels in the set's pixels. Printed per group (seen, hidden):
how many, the median and 90th percentile of the pixel error, the share beyond 3 px, and the
median confidence and σ the network gave, so that one can read whether a hidden landmark is
placed worse and whether the network says so. docs/keypoints.md ("Hidden landmarks") reads it.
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

FAR_PX = 3.0  # an error beyond this many pixels is a misplaced landmark, not noise
BATCH = 16


def landmark_predictions(checkpoint: Path, root: Path, rows: list[dict]) -> dict[str, np.ndarray]:
    """The network's decoded landmarks for ``rows`` in the set's pixels: ``pixels`` (N, 2, K,
    2), ``confidence`` and ``sigma_px`` (N, 2, K); side 0 is the left image."""
    import cv2
    import torch

    from stereo_lightning.keypoints.heatmaps import decode
    from stereo_lightning.models.keypoint import STRIDE
    from stereo_lightning.models.preprocessing import resize_area, to_chw_float
    from stereo_lightning.models.registry import load_model

    network = load_model(checkpoint).eval()
    if not hasattr(network, "landmarks"):
        raise InputError(f"--ckpt {checkpoint}: not a key-point network's checkpoint")
    _, height, width = network.input_size
    rig = Dataset(root).rig()
    scale = np.array([rig.width / width, rig.height / height])
    found = {"pixels": [], "confidence": [], "sigma_px": []}
    for start in range(0, len(rows), BATCH):
        batch = rows[start : start + BATCH]
        images = []
        for side in ("left_path", "right_path"):
            for row in batch:
                image = cv2.imread(str(root / row[side]))
                if image is None:
                    raise DatasetError(f"{root / row[side]}: missing or unreadable image")
                images.append(to_chw_float(resize_area(image[:, :, ::-1], height, width)))
        with torch.no_grad():
            heat, offsets = network(torch.from_numpy(np.stack(images)))
        decoded = decode(heat, offsets, STRIDE)
        pixels, confidence, sigma = (t.double().numpy() for t in decoded)
        n = len(batch)
        found["pixels"].append(np.stack([pixels[:n], pixels[n:]], axis=1) * scale)
        found["confidence"].append(np.stack([confidence[:n], confidence[n:]], axis=1))
        found["sigma_px"].append(np.stack([sigma[:n], sigma[n:]], axis=1) * scale.mean())
    return {key: np.concatenate(parts) for key, parts in found.items()}


def group_lines(errors, confidence, sigma, seen, hidden) -> list[str]:
    lines = []
    for name, members in (("seen", seen & ~hidden), ("hidden", seen & hidden)):
        if not members.any():
            lines.append(f"{name}: none")
            continue
        e = errors[members]
        lines.append(
            f"{name}: {members.sum()} landmarks; error median {np.median(e):.2f} px, 90th "
            f"percentile {np.percentile(e, 90):.2f} px, {100 * np.mean(e > FAR_PX):.1f} % beyond "
            f"{FAR_PX:g} px; confidence median {np.median(confidence[members]):.2f}, σ median "
            f"{np.median(sigma[members]):.2f} px"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ckpt", type=Path, required=True, help="a key-point checkpoint")
    parser.add_argument("--data", type=Path, required=True, help="a set with a depth pass")
    parser.add_argument("--split", default="test", help="the split to score")
    args = parser.parse_args(argv)
    try:
        from stereo_lightning.keypoints.labels import dataset_landmarks

        if not args.ckpt.is_file():
            raise InputError(f"--ckpt {args.ckpt}: no such checkpoint")
        labels = dataset_landmarks(args.data, split=args.split)
        if labels.hidden is None:
            raise InputError(f"{args.data}: no depth pass (render it with render.depth: true)")
        rows = Dataset(args.data).manifest(split=args.split).to_pylist()
        found = landmark_predictions(args.ckpt, args.data, rows)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    k = min(found["pixels"].shape[2], labels.pixels.shape[2])
    errors = np.linalg.norm(found["pixels"][:, :, :k] - labels.pixels[:, :, :k], axis=-1)
    seen = labels.visible[:, :, :k] & labels.valid[:, None, :k]
    hidden = labels.hidden[:, :, :k]
    print(f"{len(rows)} pairs of {args.data.name} ({args.split}), {k} landmarks an image:")
    for line in group_lines(errors, found["confidence"][:, :, :k], found["sigma_px"][:, :, :k],
                            seen, hidden):  # fmt: skip
        print("  " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main())

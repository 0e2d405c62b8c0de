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

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from scripts.landmark_args import check_checkpoint, decoded_split, landmark_parser  # noqa: E402
from stereo_lightning.errors import InputError  # noqa: E402

FAR_PX = 3.0  # an error beyond this many pixels is a misplaced landmark, not noise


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
    parser = landmark_parser(__doc__, "a set with a depth pass", "test", "the split to score")
    args = parser.parse_args(argv)
    try:
        from stereo_lightning.keypoints.labels import dataset_landmarks

        check_checkpoint(args.ckpt)
        labels = dataset_landmarks(args.data, split=args.split)
        if labels.hidden is None:
            raise InputError(f"{args.data}: no depth pass (render it with render.depth: true)")
        rows, found = decoded_split(args)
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

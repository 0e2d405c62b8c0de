"""How the rule for answering from one image moves the key points, on one split.

    .venv/bin/python scripts/keypoint_one_image_sweep.py --ckpt runs/…/best_….ckpt \\
        --data datasets/<set> [--split val] [--rules 3:1.5 4:1.5 5:1 5:1.5 5:2]

The network runs once on every pair of the split (``inference.detections``); the geometry
(``keypoints.estimator.KeypointGeometry``, through the set's nominal rig, its rotation noise
the flag's limit, the consensus at its default) then fits the detections with the stereo fit
alone and with each rule of ``--rules``, ``MORE:FACTOR`` (``keypoints.one_view.OneImageRule``:
one image answers where it explains MORE landmarks than the stereo consensus kept, or where
the stereo fit's ‖σ‖ is FACTOR times its own). One line each, as
``keypoint_consensus_sweep.py`` prints them, with the pairs one image answered. The default
rule was chosen with it on the validation splits (docs/keypoints.md, "One image").
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from scripts.keypoint_consensus_sweep import line, scores  # noqa: E402
from scripts.landmark_args import SplitToFit, check_checkpoint, landmark_parser  # noqa: E402
from stereo_lightning.errors import InputError  # noqa: E402


def parse_rule(text: str):
    """``MORE:FACTOR`` → ``OneImageRule``; anything else is refused in one line."""
    from stereo_lightning.keypoints.one_view import OneImageRule

    more, _, factor = text.partition(":")
    try:
        rule = OneImageRule(int(more), float(factor))
    except ValueError:
        raise InputError(f"--rules {text!r}: give MORE:FACTOR, e.g. 5:1.5") from None
    if rule.more_landmarks < 1 or rule.sigma_factor <= 0:
        raise InputError(f"--rules {text!r}: MORE must be 1 or more and FACTOR above 0")
    return rule


def main(argv: list[str] | None = None) -> int:
    parser = landmark_parser(__doc__, "the set to fit", "val", "the split to fit (default: val)")
    parser.add_argument("--rules", nargs="+", default=["3:1.5", "4:1.5", "5:1", "5:1.5", "5:2"],
                        help="one-image rules to try, MORE:FACTOR each")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        check_checkpoint(args.ckpt)
        rules = [parse_rule(text) for text in args.rules]
        split = SplitToFit(args)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(split.heading)
    for rule in (None, *rules):
        fitted = split.fit(one_image=rule)
        label = "stereo fit alone"
        if rule is not None:
            label = f"one image at {rule.more_landmarks} more or σ × {rule.sigma_factor:g}"
        figures = line(label, scores(fitted, split.rows, split.families))
        print(f"  {figures}; one image answered {int((fitted['images'] == 1).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

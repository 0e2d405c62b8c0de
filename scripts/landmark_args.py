"""What the key-point scripts share (keypoint_consensus_sweep.py, keypoint_one_image_sweep.py,
keypoint_hidden_errors.py): a checkpoint, a dataset and one split of it on the command line,
the network's decoded landmarks on that split, and the geometry fitted to them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.dataset import Dataset  # noqa: E402
from stereo_lightning.errors import InputError  # noqa: E402


def landmark_parser(doc: str, data_help: str, split: str, split_help: str):
    """The parser of a key-point script: ``--ckpt``, ``--data`` and ``--split``."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--ckpt", type=Path, required=True, help="a key-point checkpoint")
    parser.add_argument("--data", type=Path, required=True, help=data_help)
    parser.add_argument("--split", default=split, help=split_help)
    return parser


def check_checkpoint(path: Path) -> None:
    if not path.is_file():
        raise InputError(f"--ckpt {path}: no such checkpoint")


def decoded_split(args) -> tuple[list[dict], dict]:
    """The split's manifest rows (an empty split is refused) and the landmarks the network
    decodes on each of their pairs."""
    from stereo_lightning.inference.detections import decoded_landmarks

    rows = Dataset(args.data).manifest(split=args.split).to_pylist()
    return rows, decoded_landmarks(args.ckpt, args.data, rows)


class SplitToFit:
    """A split's rows and the network's landmarks on them, ready to be fitted every way by
    ``keypoints.estimator.KeypointGeometry`` through the set's nominal rig, the set's rotation
    noise the flag's limit, each pair's family where the set mixes them."""

    def __init__(self, args):
        """Refuses (``InputError``) a set that is not one, or an empty split."""
        from stereo_lightning.dataset.card import receiver_families, rotation_noise_deg

        dataset = Dataset(args.data)
        self.rows, self.found = decoded_split(args)
        self.names = receiver_families(dataset.card())
        self.families = None
        if len(self.names) > 1:
            self.families = [row.get("receiver_family") or self.names[0] for row in self.rows]
        self.noise = rotation_noise_deg(dataset.card())
        self.rig = dataset.rig()
        self.heading = f"{len(self.rows)} pairs of {args.data.name} ({args.split}), {args.ckpt}:"

    def fit(self, **options) -> dict:
        """``KeypointGeometry.fit_detections``'s answer on every pair, the geometry built with
        ``options`` (``consensus_sigmas``, ``one_image``)."""
        from stereo_lightning.keypoints.estimator import KeypointGeometry
        from stereo_lightning.models.keypoint import STRIDE

        rig, names = self.rig, self.names
        # The detections are in the set's pixels already: the geometry's input size is the rig's.
        geometry = KeypointGeometry(
            rig, names if self.families else names[0], (rig.width, rig.height), STRIDE,
            max_attitude_deg=self.noise, **options,
        )  # fmt: skip
        found = self.found
        return geometry.fit_detections(found["pixels"], found["confidence"], found["sigma_px"],
                                       families=self.families)  # fmt: skip

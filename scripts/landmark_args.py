"""What the key-point scripts share (keypoint_consensus_sweep.py, keypoint_hidden_errors.py):
a checkpoint, a dataset and one split of it on the command line, and the network's decoded
landmarks on that split."""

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

"""dataset.json, the dataset card: what made the data and how to interpret it.

It records the config (with the seed resolved), the rig (K in pixels, both camera-to-world
poses, baseline, resolution), the engine, the Blender and project versions, the counts per
split and the command that created it. It also identifies the dataset: a render into a folder
whose card records another config is refused.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import stereo_lightning
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.config import StudioConfig, first_difference
from stereo_lightning.studio.manifest import CARD_NAME
from stereo_lightning.studio.plan import frames_per_sequence, split_counts

CARD_FORMAT = 1


def build_card(config: StudioConfig, blender_version: str | None, command: list[str]) -> dict:
    rig = StereoRig.from_config(config.camera)
    frames = frames_per_sequence(config)
    return {
        "format": CARD_FORMAT,
        "name": config.name,
        "kind": config.kind,
        "seed": config.seed,
        "config": config.to_dict(),
        "camera": rig.card(),
        "engine": config.render.engine,
        "blender_version": blender_version,
        "project_version": stereo_lightning.__version__,
        "sequences": config.count,
        "frames_per_sequence": frames,
        "frames": config.count * frames,
        "splits": split_counts(config),
        "degradations": config.degradations(),
        "created_by": " ".join(command),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def card_path(root: Path) -> Path:
    return Path(root) / CARD_NAME


def write_card(root: Path, card: dict) -> None:
    """Atomically: a reader never sees half a card."""
    path = card_path(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(card, indent=2) + "\n")
    os.replace(tmp, path)


def read_card(root: Path) -> dict | None:
    """The card at ``root``, None if there is none; ValueError if it is not a card."""
    path = card_path(root)
    if not path.is_file():
        return None
    try:
        card = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable dataset card ({error})") from None
    if not isinstance(card, dict) or "config" not in card or "name" not in card:
        raise ValueError(f"{path}: not a dataset card of this project")
    return card


def config_mismatch(card: dict[str, Any], config: StudioConfig) -> str | None:
    """The first config key where the card's dataset differs from ``config``, or None."""
    return first_difference(card["config"], config.to_dict())

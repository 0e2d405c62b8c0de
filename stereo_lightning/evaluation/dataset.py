"""What the evaluation reads from a dataset folder: its card's rig and its manifest's labels.

The card (``dataset.json``) is written by the renderer with the rig of
``stereo_lightning.studio.camera.StereoRig.card()`` under a ``camera`` (or ``rig``) key. The
evaluation needs only the focal length in pixels and the baseline (for disparity pixels); the
classical baseline needs the whole rig, rebuilt here as a StereoRig and checked against the
recorded K, so a card written with other conventions is refused rather than misread.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from stereo_lightning.errors import InputError
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.manifest import CARD_NAME, ManifestError, read_manifest


class DatasetError(InputError):
    """A dataset folder the evaluation cannot use; the message names the file and the problem."""


def read_card(root: Path) -> dict:
    path = Path(root) / CARD_NAME
    if not path.is_file():
        raise DatasetError(f"{path}: no dataset card")
    try:
        card = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise DatasetError(f"{path}: not valid JSON ({error})") from error
    if not isinstance(card, dict):
        raise DatasetError(f"{path}: the card is not a JSON object")
    return card


def _rig_section(card: dict) -> dict | None:
    for key in ("camera", "rig"):
        section = card.get(key)
        if isinstance(section, dict) and "baseline_m" in section:
            return section
    return None


def rig_from_card(card: dict, source: str = CARD_NAME) -> StereoRig | None:
    """The card's rig, or None when the card records no baseline (an incomplete card)."""
    section = _rig_section(card)
    if section is None:
        return None
    try:
        width, height = (int(v) for v in section["resolution"])
        baseline = float(section["baseline_m"])
        hfov = section.get("hfov_deg")
        if hfov is None:
            focal = float(section["focal_px"])
            hfov = float(np.degrees(2 * np.arctan(width / 2 / focal)))
        rig = StereoRig(width, height, float(hfov), baseline)
    except (KeyError, TypeError, ValueError) as error:
        raise DatasetError(f"{source}: camera section incomplete or malformed ({error})") from error
    if "K" in section and not np.allclose(np.asarray(section["K"], float), rig.K, rtol=1e-6):
        raise DatasetError(f"{source}: recorded K disagrees with a {width}x{height}, {hfov}° rig")
    return rig


def dataset_rig(root: Path) -> StereoRig | None:
    return rig_from_card(read_card(root), str(Path(root) / CARD_NAME))


def manifest_labels(root: Path, split: str | None = None) -> dict[str, np.ndarray]:
    """sample_id and x, y, z (and split) of the dataset's manifest, optionally of one split."""
    try:
        table = read_manifest(Path(root), columns=["sample_id", "x", "y", "z", "split"])
    except ManifestError as error:
        raise DatasetError(str(error)) from error
    columns = {
        name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names
    }
    if split is not None:
        keep = columns["split"] == split
        if not keep.any():
            raise DatasetError(f"{root}: split {split!r} is empty or absent in the manifest")
        columns = {name: values[keep] for name, values in columns.items()}
    return columns

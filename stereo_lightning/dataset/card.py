"""dataset.json, the dataset card: what made the data and how to interpret it.

It records the config (with the seed resolved), the rig (K in pixels, both camera-to-world
poses, baseline, resolution), the engine, the Blender and project versions, the counts per
split and the command that created it, and, as a dataset card should, what the data are for
and what they leave out (``intended_use``, ``limitations``: read from the config, so they stay
true to it). It also identifies the dataset: a render into a folder whose card records another
config is refused.
"""

from __future__ import annotations

import hashlib
import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import stereo_lightning
from stereo_lightning.dataset.atomic import write_atomically
from stereo_lightning.dataset.manifest import CARD_NAME
from stereo_lightning.errors import InputError
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.config import (
    REPO_ROOT,
    StudioConfig,
    config_from_dict,
    first_difference,
    to_plain,
)
from stereo_lightning.studio.plan import frames_per_sequence, split_counts
from stereo_lightning.studio.receivers import families_of
from stereo_lightning.studio.rig_error import error_for_sequence
from stereo_lightning.studio.scene_draws import texture_choices

CARD_FORMAT = 1


def build_card(config: StudioConfig, blender_version: str | None, command: list[str]) -> dict:
    rig = StereoRig.from_config(config.camera)
    frames = frames_per_sequence(config)
    splits = split_counts(config)
    return {
        "format": CARD_FORMAT,
        "name": config.name,
        "kind": config.kind,
        "seed": config.seed,
        "config": config.to_dict(),
        "camera": camera_section(config, rig),
        "engine": config.render.engine,
        "blender_version": blender_version,
        "project_version": stereo_lightning.__version__,
        "sequences": sum(c["sequences"] for c in splits.values()),
        "frames_per_sequence": frames,
        "frames": sum(c["frames"] for c in splits.values()),
        "splits": splits,
        "degradations": config.degradations(),
        "calibration_error": calibration_error_section(config, rig),
        "intended_use": INTENDED_USE,
        "limitations": limitations(config),
        "created_by": " ".join(command),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


INTENDED_USE = (
    "Training and comparing estimators of a receiver aircraft's position (and attitude) from a "
    "rigid, calibrated, boom-mounted stereo rig, and benchmarking them against classical "
    "stereo on identical test splits; not a substitute for flight data."
)


def limitations(config: StudioConfig) -> list[str]:
    """What a user of these data must not assume, from the config that made them."""
    scene, sampling = config.scene, config.sampling
    notes = []
    if scene.ground.enabled and scene.ground.per_sequence.enabled:
        notes.append(
            f"the ground drawn per sequence from {len(texture_choices(config))} texture(s), "
            "slid, turned and at varied depth (manifest columns ground_*): still flat "
            "farmland-like terrain, no relief, no buildings, no water"
        )
    elif scene.ground.enabled:
        notes.append(
            f"one ground texture ({scene.ground.texture}) {scene.ground.depth_below_m:g} m below "
            "the rig in every frame: the background of |L - R| never changes, so a model can "
            "learn to ignore it"
        )
    else:
        notes.append("no ground: plain sky behind every subject")
    families = families_of(config)
    if len(families) > 1:
        notes.append(
            f"procedural receivers of {len(families)} families ({', '.join(families)}), one "
            "per sequence (manifest column receiver_family); no other aircraft in view"
        )
    else:
        subject = scene.receiver.model if scene.subject == "receiver" else scene.subject
        subject = f"{subject}: {families[0]}" if families else subject
        notes.append(f"one subject ({subject}); no other aircraft in view")
    if scene.sun.per_sequence.enabled or scene.sky_color_per_sequence > 0:
        lit = "the sun drawn per sequence" if scene.sun.per_sequence.enabled else "a fixed sun"
        sky = ", the sky colour drawn per sequence" if scene.sky_color_per_sequence > 0 else ""
        where = " (Workbench ignores the sun: its studio light is fixed)"
        notes.append(f"{lit}{sky}{where if config.render.engine == 'workbench' else ''}")
    else:
        notes.append(
            f"lighting fixed for the whole dataset (sun at {scene.sun.elevation_deg:g} deg "
            f"elevation, {scene.sun.azimuth_deg:g} deg azimuth; {config.render.engine} renderer)"
        )
    if config.camera.right_error.enabled:
        notes.append(
            "the right camera is miscalibrated (calibration_error): a model or a stereo matcher "
            "that assumes the nominal rig sees a biased disparity; renders are noise-free"
        )
    else:
        notes.append("an exact rig (no calibration error) and noise-free renders")
    if sampling.rotation_noise_deg == 0:
        notes.append("the receiver at its nominal attitude in every frame")
    return notes


def camera_section(config: StudioConfig, rig: StereoRig) -> dict:
    """The nominal rig. Where the right camera is miscalibrated, its ``right_error`` says so
    and what the error is, instead of the nominal rig's zeros that a reader would take for
    the truth (the per-pair values: the manifest; the rule: ``calibration_error``)."""
    section = rig.card()
    error = config.camera.right_error
    if error.enabled:
        section["right_error"] = {
            "nominal": section["right_error"],
            "true_differs": True,
            "fixed": {k: v for k, v in to_plain(error).items() if k != "per_sequence"},
            "per_sequence_half_width": to_plain(error.per_sequence),
            "see": "calibration_error (the rule) and the manifest's right_*_error_deg and "
            "baseline_scale columns (each pair's true values)",
        }
    return section


def calibration_error_section(config: StudioConfig, rig: StereoRig) -> dict:
    """How the true right camera differs from the nominal rig in ``camera``: the rule, and
    for an error without per-sequence spread the true right pose itself."""
    error = config.camera.right_error
    section = {
        "enabled": error.enabled,
        "rule": (
            "true right camera = nominal right camera turned by R = Rz(yaw) Ry(pitch) Rx(roll) "
            "about world axes through its centre, at left centre + baseline_scale x nominal "
            "offset; per sequence: the fixed values plus uniform draws within +/- per_sequence, "
            "seeded by (seed, sequence_id, 'rig_error'); each frame's values are in the "
            "manifest columns right_*_error_deg and baseline_scale (docs/reference/data-format.md)"
        ),
        "fixed": {k: v for k, v in to_plain(error).items() if k != "per_sequence"},
        "per_sequence_half_width": to_plain(error.per_sequence),
    }
    if error.enabled and not any(to_plain(error.per_sequence).values()):
        true = rig.with_error(error_for_sequence(error, config.seed or 0, 0))
        section["true_pose_right"] = true.pose("right").tolist()
    return section


def receiver_families(card: dict) -> list[str]:
    """The receiver families a card's set mixes (the A-10-class alone in most sets)."""
    receiver = ((card.get("config") or {}).get("scene") or {}).get("receiver") or {}
    return list(receiver.get("families") or ["a10"])


def rotation_noise_deg(card: dict) -> float | None:
    """A card's per-axis attitude spread (``sampling.rotation_noise_deg``), None if unset."""
    noise = ((card.get("config") or {}).get("sampling") or {}).get("rotation_noise_deg")
    return None if noise is None else float(noise)


def rig_hfov_deg(card: dict) -> float | None:
    """A card's horizontal field of view (the rig a figure was measured on), None if unset."""
    hfov = ((card.get("config") or {}).get("camera") or {}).get("hfov_deg")
    return None if hfov is None else float(hfov)


def card_path(root: Path) -> Path:
    return Path(root) / CARD_NAME


DIGEST_KEY = "digest"


def card_digest(card: dict) -> str:
    """SHA-256 of the card's content without its digest (keys sorted): a card edited by hand
    after rendering (a baseline, a focal length) no longer matches it, and readers refuse it."""
    content = {k: v for k, v in card.items() if k != DIGEST_KEY}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def write_card(root: Path, card: dict) -> None:
    """Atomically (a reader never sees half a card), with its digest, and beside it the card
    for people, ``README.md``, filled from docs/dataset-card-template.md."""
    path = card_path(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    card = {**card, DIGEST_KEY: card_digest(card)}
    _write_atomically(path, json.dumps(card, indent=2) + "\n")
    _write_atomically(Path(root) / HUMAN_CARD_NAME, human_card(card))


HUMAN_CARD_NAME = "README.md"
HUMAN_CARD_TEMPLATE = REPO_ROOT / "docs" / "dataset-card-template.md"


def human_card(card: dict) -> str:
    """The Markdown card of a dataset: the template with the card's values filled in."""
    camera = card.get("camera") or {}
    width, height = camera.get("resolution", ["?", "?"])
    splits = card.get("splits") or {}
    rows = [f"| {n} | {c['sequences']} | {c['frames']} |" for n, c in splits.items()]
    config = card.get("config") or {}
    render = config.get("render") or {}
    extras = [name for name, on in (("depth", render.get("depth")), ("masks", render.get("mask")))
              if on]  # fmt: skip
    values = {
        "name": card.get("name", "?"),
        "kind_text": "Single stereo pairs" if card.get("kind") != "sequence" else "Sequences",
        "frames": card.get("frames", "?"),
        "sequences": card.get("sequences", "?"),
        "engine": card.get("engine", "?"),
        "blender_version": card.get("blender_version") or "unknown",
        "project_version": card.get("project_version", "?"),
        "width": width,
        "height": height,
        "baseline_m": camera.get("baseline_m", "?"),
        "hfov_deg": camera.get("hfov_deg", "?"),
        "seed": card.get("seed", "?"),
        "split_rows": "\n".join(rows),
        "degradations": ", ".join(card.get("degradations") or []) or "nothing",
        "intended_use": card.get("intended_use", ""),
        "limitations": "\n".join(f"- {note}" for note in card.get("limitations") or []),
        "extras": f", with {' and '.join(extras)}" if extras else "",
        "created_by": card.get("created_by", "?"),
        "created_utc": card.get("created_utc", "?"),
    }
    return HUMAN_CARD_TEMPLATE.read_text().format(**values)


def _write_atomically(path: Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text))


def config_mismatch(card: dict[str, Any], config: StudioConfig) -> str | None:
    """The first config key where the card's dataset differs from ``config``, or None. The
    card's config is read through today's schema first, so a key added since (with its
    default) does not orphan a dataset rendered before it existed."""
    recorded = card["config"]
    try:
        recorded = config_from_dict(recorded).to_dict()
    except InputError:
        pass  # a key since removed or renamed: compared as written, so it is reported
    return first_difference(recorded, config.to_dict())

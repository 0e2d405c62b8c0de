"""Domain randomisation for training: the train split's pairs degraded per sample, cached.

A degradation config (the degrade command's format, ``stereo_lightning.studio.degrade``) names
what a real camera may add; each training sample gets its own draw of it, seeded from (seed,
sequence, copy), with ``copies`` draws per sample, so the train split grows ``copies``-fold.
The draws are applied to the clean renders at their native size, before the difference image
and the resize, exactly as the degrade command applies them, and land in the decoded cache
(one build; every epoch reads them for free). Validation and test splits stay clean, so early
stopping and the thesis's numbers measure the same task; `make robustness` measures the rest.

Within a sequence every frame shares its draw (one camera, one condition), with its own noise.
Haze needs the depth pass and motion blur from ``exposure_s`` the trajectory; neither is drawn
here (give ``length_px`` for blur).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_lightning.errors import InputError


class RandomiseError(InputError):
    """Bad input: the message is the one line printed."""


@dataclass(frozen=True)
class TrainDegradations:
    steps: tuple[dict, ...]
    seed: int | None  # None: the dataset's seed
    copies: int
    source: str

    @property
    def key(self) -> str:
        text = json.dumps([list(self.steps), self.seed, self.copies], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


def load_train_degradations(path: str | Path, copies: int = 1) -> TrainDegradations:
    from stereo_lightning.studio.degrade import DegradeError, load_degradation_config

    if copies < 1:
        raise RandomiseError(f"train_degradation_copies must be at least 1, got {copies}")
    try:
        config = load_degradation_config(Path(path))
    except DegradeError as error:
        raise RandomiseError(f"train_degradations: {error}") from None
    for index, step in enumerate(config["degradations"]):
        if step["kind"] == "haze":
            raise RandomiseError(
                f"train_degradations: degradations[{index}]: haze needs the depth pass; "
                "make a hazy copy with the degrade command instead"
            )
        if "exposure_s" in step:
            raise RandomiseError(
                f"train_degradations: degradations[{index}].exposure_s: needs the "
                "trajectory; give length_px"
            )
    return TrainDegradations(tuple(config["degradations"]), config["seed"], copies, str(path))


def degrade_pair(
    left: np.ndarray,
    right: np.ndarray,
    degradations: TrainDegradations,
    seed: int,
    sequence_id: int,
    frame: int,
    copy: int,
    rig: dict,
) -> tuple[np.ndarray, np.ndarray]:
    """One frame's two images under draw ``copy`` of its sequence."""
    from stereo_lightning.studio.degrade import degrade_image, draw_parameters
    from stereo_lightning.studio.seeding import generator

    steps = list(degradations.steps)
    parameters = [
        draw_parameters(step, generator(seed, sequence_id, f"randomise/{copy}/{i}/{step['kind']}"))
        for i, step in enumerate(steps)
    ]
    out = []
    for side, image in (("left", left), ("right", right)):

        def rng_for(index, side=side):
            purpose = f"randomise/{copy}/{index}/{steps[index]['kind']}/{frame}/{side}"
            return generator(seed, sequence_id, purpose)

        out.append(degrade_image(image, steps, parameters, rig, None, rng_for))
    return out[0], out[1]

"""Per-sequence ground, sun and sky: what changes around the receiver from one sequence to the
next, drawn before anything renders.

The thesis renders one ground texture at one place under every frame, one sun and one sky,
so |L − R| has the same background everywhere and a network can learn to ignore it. With the
``per_sequence`` half-widths of a render config, each sequence draws (uniformly, seeded by
(dataset seed, sequence, "scene")) its own

- ground: which texture (the config's, or one of ``texture_seeds`` / ``textures``), how far
  the texture slides along X and Y and turns about the vertical, and the ground's depth;
- sun: elevation, azimuth and strength (Cycles only: Workbench lights every scene with its
  camera-space studio light and casts no shadows here, so the sun changes nothing there);
- sky: its colour, each channel moved by up to ± ``sky_color_per_sequence`` (both engines).

All frames of a sequence share their draw (one flight, one place, one time of day). The draws
are manifest columns (docs/reference/data-format.md), so a reader knows each frame's conditions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_lightning.studio import seeding
from stereo_lightning.studio.config import PROCEDURAL, StudioConfig

PROCEDURAL_PREFIX = f"{PROCEDURAL}:"  # "procedural:<seed>": the procedural tile of that seed

# Manifest columns in this order (SceneDraw.values()).
MANIFEST_COLUMNS = (
    "ground_texture",
    "ground_offset_x_m",
    "ground_offset_y_m",
    "ground_rotation_deg",
    "ground_depth_m",
    "sun_elevation_deg",
    "sun_azimuth_deg",
    "sun_strength",
    "sky_red",
    "sky_green",
    "sky_blue",
)


@dataclass(frozen=True)
class SceneDraw:
    ground_texture: str  # "procedural:<seed>" or an image file name
    ground_offset_x_m: float
    ground_offset_y_m: float
    ground_rotation_deg: float
    ground_depth_m: float
    sun_elevation_deg: float
    sun_azimuth_deg: float
    sun_strength: float
    sky_red: float
    sky_green: float
    sky_blue: float

    def values(self) -> tuple:
        return tuple(getattr(self, name) for name in MANIFEST_COLUMNS)

    @classmethod
    def from_row(cls, row: dict) -> SceneDraw:
        return cls(**{name: row[name] for name in MANIFEST_COLUMNS})

    @property
    def sky_color(self) -> tuple[float, float, float]:
        return (self.sky_red, self.sky_green, self.sky_blue)


def texture_choices(config: StudioConfig) -> list[str]:
    """Every texture a sequence may draw, the config's own first."""
    ground = config.scene.ground
    procedural = ground.texture == PROCEDURAL
    own = f"{PROCEDURAL_PREFIX}{ground.texture_seed}" if procedural else ground.texture
    spread = ground.per_sequence
    extra = [f"{PROCEDURAL_PREFIX}{seed}" for seed in spread.texture_seeds] + list(spread.textures)
    return [own, *[name for name in extra if name != own]]


def draw_for_sequence(config: StudioConfig, seed: int, sequence_id: int) -> SceneDraw:
    scene = config.scene
    ground, sun = scene.ground, scene.sun
    spread, sun_spread = ground.per_sequence, sun.per_sequence
    rng = seeding.generator(seed, sequence_id, seeding.SCENE)
    # Always the same number of draws in the same order: a change to one half-width moves no
    # other quantity of any sequence.
    u = rng.uniform(-1.0, 1.0, size=10)
    choices = texture_choices(config)
    texture = choices[min(int(rng.random() * len(choices)), len(choices) - 1)]
    sky = np.clip(np.asarray(scene.sky_color[:3]) + u[7:10] * scene.sky_color_per_sequence, 0, 1)
    return SceneDraw(
        ground_texture=texture,
        ground_offset_x_m=float(u[0] * spread.offset_m + 0.0),  # + 0.0: never −0.0
        ground_offset_y_m=float(u[1] * spread.offset_m + 0.0),
        ground_rotation_deg=float(u[2] * spread.rotation_deg + 0.0),
        ground_depth_m=float(ground.depth_below_m + u[3] * spread.depth_below_m),
        sun_elevation_deg=float(sun.elevation_deg + u[4] * sun_spread.elevation_deg),
        sun_azimuth_deg=float(sun.azimuth_deg + u[5] * sun_spread.azimuth_deg),
        sun_strength=float(sun.strength + u[6] * sun_spread.strength),
        sky_red=float(sky[0]),
        sky_green=float(sky[1]),
        sky_blue=float(sky[2]),
    )

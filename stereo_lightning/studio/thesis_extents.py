"""Which camera did the thesis use? Its sets' stated extents against what the sampler gives.

The thesis never states its field of view, but it states what its sampler produced: the Y and
Z extents of every set (3.2.1, 4.1.2, 4.2.2) and the sphere grid's count (2.2.1). The studio's
sampler decides every placement from the rig alone (no rendering), so each candidate rig is
scored in seconds: plan the set, measure its extents, compare them with the thesis's.

Pure numpy (no bpy, no torch): ``scripts/fit_thesis_rig.py`` runs the scan and writes the
report; docs/thesis.md says what the chosen rig rests on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_lightning.studio.config import StudioConfig, load_config
from stereo_lightning.studio.plan import build_plan


@dataclass(frozen=True)
class StatedSet:
    """One set as the thesis describes it: the render config that follows its rules and the
    extents it states, in metres (None: not stated). ``half_y`` / ``half_z`` are the stated
    symmetric extents (|Y| ≤ half_y); ``where`` cites the passage."""

    key: str
    config: str
    where: str
    half_y: float | None = None
    half_z: float | None = None
    x_range: tuple[float, float] | None = None
    count: int | None = None
    # Pairs at 12–50 m: the thesis gives the extents "at maximum distance" only.
    near_x_m: float | None = None


THESIS_SETS = (
    StatedSet("pairs-12-20", "cnn-12-20-bg", "3.2.1", half_y=8.0, half_z=5.0),
    StatedSet("pairs-12-50", "cnn-12-50", "4.1.2", half_y=30.0, half_z=25.0, near_x_m=45.0),
    StatedSet(
        "sequences-12-20", "rnn-12-20", "4.2.2", half_y=4.0, half_z=2.5, x_range=(12.0, 20.0)
    ),
    StatedSet(
        "sequences-12-50", "rnn-12-50", "4.2.2", half_y=8.0, half_z=8.0, x_range=(12.0, 45.0)
    ),
    StatedSet("sphere-grid", "sphere", "2.2.1", count=229),
)


@dataclass(frozen=True)
class Extents:
    """What one planned set spans (labels: the last frame of each sequence)."""

    count: int
    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]
    sd_y: float
    sd_z: float

    def as_dict(self) -> dict:
        return {
            "count": self.count,
            "x": list(self.x),
            "y": list(self.y),
            "z": list(self.z),
            "sd_y": self.sd_y,
            "sd_z": self.sd_z,
        }


def measure(config: StudioConfig, near_x_m: float | None = None) -> Extents:
    """The extents of ``config``'s plan; ``near_x_m`` keeps only labels beyond that depth."""
    plan = build_plan(config)
    frame = np.asarray(plan["frame_index"])
    last = frame == frame.max()
    x, y, z = (np.asarray(plan[axis])[last] for axis in "xyz")
    if near_x_m is not None:
        keep = x >= near_x_m
        x, y, z = x[keep], y[keep], z[keep]
    return Extents(
        count=int(last.sum()),
        x=(float(x.min()), float(x.max())),
        y=(float(y.min()), float(y.max())),
        z=(float(z.min()), float(z.max())),
        sd_y=float(y.std()),
        sd_z=float(z.std()),
    )


def relative_errors(stated: StatedSet, found: Extents) -> dict[str, float]:
    """Sampled over stated, minus one, for each thing the thesis states: ``y``/``z`` compare
    the larger |extent| with the stated half-width, ``z_asymmetry`` is (max + min) / 2 over the
    stated half-width (0 for a centred spread), ``count`` the sphere grid's size."""
    errors = {}
    if stated.half_y is not None:
        errors["y"] = max(abs(v) for v in found.y) / stated.half_y - 1
    if stated.half_z is not None:
        errors["z"] = max(abs(v) for v in found.z) / stated.half_z - 1
        errors["z_asymmetry"] = (found.z[0] + found.z[1]) / 2 / stated.half_z
    if stated.x_range is not None:
        errors["x_span"] = (found.x[1] - found.x[0]) / (stated.x_range[1] - stated.x_range[0]) - 1
    if stated.count is not None:
        errors["count"] = found.count / stated.count - 1
    return errors


def scan(
    hfovs_deg: list[float],
    config_dir,
    pairs: int = 4000,
    sequences: int = 2000,
    seed: int = 2022,
    overrides: dict | None = None,
) -> list[dict]:
    """Every thesis set planned at every candidate field of view; one row per (hfov, set)."""
    rows = []
    for hfov in hfovs_deg:
        for stated in THESIS_SETS:
            path = f"{config_dir}/{stated.config}.yaml"
            changes = {"camera.hfov_deg": float(hfov), "seed": seed, **(overrides or {})}
            if stated.count is not None:  # the grid's size is what is measured
                config = _whole_grid(path, changes)
            else:
                kind = load_config(path).kind
                changes["count"] = sequences if kind == "sequence" else pairs
                config = load_config(path, changes)
            found = measure(config, stated.near_x_m)
            rows.append(
                {
                    "hfov_deg": float(hfov),
                    "set": stated.key,
                    "extents": found.as_dict(),
                    "errors": relative_errors(stated, found),
                }
            )
    return rows


def _whole_grid(path, changes: dict) -> StudioConfig:
    """A sphere-grid config whose count is the grid's own size at this rig."""
    from stereo_lightning.studio.camera import StereoRig
    from stereo_lightning.studio.samplers import sphere_grid

    config = load_config(path, changes)
    rig = StereoRig.from_config(config.camera)
    size = len(sphere_grid(rig, config.sampling.sphere_grid, config.scene.sphere_radius_m))
    return load_config(path, {**changes, "count": size})


def score(rows: list[dict], hfov_deg: float, terms: tuple[str, ...] = ("y",)) -> float:
    """Root mean square of the named relative errors over every set at one field of view."""
    values = [
        row["errors"][term]
        for row in rows
        if row["hfov_deg"] == hfov_deg
        for term in terms
        if term in row["errors"]
    ]
    return float(np.sqrt(np.mean(np.square(values)))) if values else float("nan")

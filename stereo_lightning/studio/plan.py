"""The plan: every frame of a dataset decided from the config and the seed alone, before any
rendering. Renderers only execute rows of it, so a row does not depend on which shard or worker
renders it, or on whether the run was resumed.

A *sequence* is the unit of sharding and splitting: four frames for ``kind: sequence``, one
frame otherwise (then sequence_id == sample_id).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from stereo_lightning.dataset.manifest import SCHEMA, schema_for
from stereo_lightning.studio import seeding
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.config import StudioConfig
from stereo_lightning.studio.receivers import families_of, family_for_sequence
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS as RIG_ERROR_COLUMNS
from stereo_lightning.studio.rig_error import error_for_sequence
from stereo_lightning.studio.samplers import (
    SamplingError,
    sample_rotation,
    sample_single_position,
    sphere_grid,
    visibility_for,
)
from stereo_lightning.studio.scene_draws import MANIFEST_COLUMNS as SCENE_COLUMNS
from stereo_lightning.studio.scene_draws import draw_for_sequence
from stereo_lightning.studio.splits import assign_splits, train_subset
from stereo_lightning.studio.trajectories import VARIANTS, sample_trajectory

IMAGE_DIR = "images"
PATH_COLUMNS = (
    "left_path",
    "right_path",
    "left_depth_path",
    "right_depth_path",
    "left_mask_path",
    "right_mask_path",
)


def frames_per_sequence(config: StudioConfig) -> int:
    if config.kind == "sequence":
        return len(VARIANTS[config.sampling.trajectory.variant].times_s)
    return 1


def shard_sequences(total: int, shard_index: int, shard_count: int) -> np.ndarray:
    """Sequence ids of shard I of N: every N-th sequence starting at I. The shards partition
    the dataset and each one gets a fair mix of splits and distances."""
    if not 0 <= shard_index < shard_count:
        raise ValueError(f"shard {shard_index}/{shard_count}: need 0 <= I < N")
    return np.arange(shard_index, total, shard_count, dtype=np.int64)


def frame_paths(sequence_id: int, frame_index: int, depth: bool, mask: bool) -> dict:
    """Relative paths of one frame's files; None for the outputs that are not rendered."""
    stem = f"{IMAGE_DIR}/{sequence_id:06d}/{frame_index:02d}"
    return {
        "left_path": f"{stem}-left.png",
        "right_path": f"{stem}-right.png",
        "left_depth_path": f"{stem}-left-depth.exr" if depth else None,
        "right_depth_path": f"{stem}-right-depth.exr" if depth else None,
        "left_mask_path": f"{stem}-left-mask.png" if mask else None,
        "right_mask_path": f"{stem}-right-mask.png" if mask else None,
    }


def sphere_positions(config: StudioConfig, rig: StereoRig, seed: int) -> np.ndarray:
    """The grid points the dataset uses: the whole grid in sweep order, or, when ``count`` is
    smaller, a seeded subset of it kept in sweep order."""
    grid = sphere_grid(rig, config.sampling.sphere_grid, config.scene.sphere_radius_m)
    if config.count > len(grid):
        raise SamplingError(
            f"count: {config.count} exceeds the {len(grid)} points of the sphere grid"
        )
    if config.count == len(grid):
        return grid
    chosen = seeding.generator(seed, 0, seeding.SUBSET).permutation(len(grid))[: config.count]
    return grid[np.sort(chosen)]


def build_plan(config: StudioConfig, sequences=None, on_sequence=None) -> pa.Table:
    """Manifest rows (sorted by sample_id) of the given sequence ids, or of all of them;
    ``on_sequence()`` is called after each sequence is planned (a progress bar's update)."""
    if config.seed is None:
        raise ValueError("build_plan needs a resolved seed (the command line draws one)")
    seed = config.seed
    total = config.count
    ids = np.arange(total) if sequences is None else np.unique(np.asarray(sequences, np.int64))
    if ids.size and (ids[0] < 0 or ids[-1] >= total):
        raise ValueError(f"sequence ids must lie in [0, {total})")
    rig = StereoRig.from_config(config.camera)
    frames = frames_per_sequence(config)
    split_of = assign_splits(seed, config.splits, total)
    kept = config.render.kept_splits()
    if kept is not None:  # the same poses, the named splits' sequences only
        ids = ids[np.isin(split_of[ids], kept)]
        ids = only_fraction_of(ids, config, split_of)
    noise = config.sampling.rotation_noise_deg
    x_range = config.sampling.x_range_m

    if config.kind == "sphere_grid":
        grid = sphere_positions(config, rig, seed)
    else:
        # A user's model (no family) is taken to share the A-10's outline (samplers.py).
        names = families_of(config) or ("a10",)
        visibility = {name: visibility_for(config, rig, name) for name in names}
    variant = VARIANTS[config.sampling.trajectory.variant]

    columns = {name: [] for name in SCHEMA.names}
    degradations = config.degradations()
    right_error = config.camera.right_error
    for sequence_id in ids.tolist():
        rotation = sample_rotation(seed, sequence_id, noise)
        rig_error = error_for_sequence(right_error, seed, sequence_id).values()
        scene_draw = draw_for_sequence(config, seed, sequence_id).values()
        family = family_for_sequence(config, seed, sequence_id)
        seen_by = None if config.kind == "sphere_grid" else visibility[family or "a10"]
        if config.kind == "sphere_grid":
            times, positions = np.zeros(1), grid[sequence_id][None]
        elif config.kind == "single":
            position = sample_single_position(seed, sequence_id, x_range, rotation, rig, seen_by)
            times, positions = np.zeros(1), position[None]
        else:
            trajectory = sample_trajectory(
                seed, sequence_id, variant, x_range, rotation, rig, seen_by
            )
            times, positions = trajectory.times_s, trajectory.positions
        if on_sequence is not None:
            on_sequence()
        for frame_index in range(frames):
            columns["sample_id"].append(sequence_id * frames + frame_index)
            columns["sequence_id"].append(sequence_id)
            columns["frame_index"].append(frame_index)
            columns["time"].append(float(times[frame_index]))
            for axis, value in zip("xyz", positions[frame_index], strict=True):
                columns[axis].append(float(value))
            for name, value in zip(("roll", "pitch", "yaw"), rotation, strict=True):
                columns[name].append(float(value))
            columns["split"].append(split_of[sequence_id])
            paths = frame_paths(sequence_id, frame_index, config.render.depth, config.render.mask)
            for name, value in paths.items():
                columns[name].append(value)
            columns["degradations"].append(list(degradations))
            for name, value in zip(RIG_ERROR_COLUMNS, rig_error, strict=True):
                columns[name].append(value)
            for name, value in zip(SCENE_COLUMNS, scene_draw, strict=True):
                columns[name].append(value)
            columns["receiver_family"].append(family)
    return pa.Table.from_pydict(columns, schema=schema_for(config.name))


def only_fraction_of(ids: np.ndarray, config: StudioConfig, split_of: np.ndarray) -> np.ndarray:
    """``ids`` (a shard's, or all) less the train sequences outside ``render.only_fraction``:
    the subset is drawn over the whole train split, so every shard keeps the same pairs."""
    train = np.flatnonzero(split_of == "train")
    kept = train_subset(len(train), config.render.only_fraction or 1.0)
    return ids if kept is None else ids[np.isin(ids, train[kept])]


def split_counts(config: StudioConfig) -> dict[str, dict[str, int]]:
    """Sequences and frames per split of the whole dataset (for the card)."""
    splits = assign_splits(config.seed, config.splits, config.count).astype(str)
    if config.render.kept_splits() is not None:
        splits = splits[np.isin(splits, config.render.kept_splits())]
        kept = train_subset(len(splits), config.render.only_fraction or 1.0)
        splits = splits if kept is None else splits[kept]
    names, counts = np.unique(splits, return_counts=True)
    frames = frames_per_sequence(config)
    return {
        str(name): {"sequences": int(n), "frames": int(n) * frames}
        for name, n in zip(names, counts, strict=True)
    }

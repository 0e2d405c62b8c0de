"""Trimmed point-to-point ICP of a partial sensed cloud onto the receiver's model cloud.

The sensed cloud sees one side of the aircraft, partly occluded (by itself, by the boom) and
with stereo outliers; the model cloud covers the whole surface. So correspondences go sensed →
model (each sensed point to its nearest model point: surfaces the cameras do not see simply go
unmatched), the model is restricted to surfaces facing the camera at the current pose (so a
sensed point on the underside of a thin wing is not pulled to its top), and each iteration
keeps only the closest ``trim`` fraction of pairs (trimmed ICP, robust to the outliers and to
sensed points with no model counterpart). Each step solves the rigid transform in closed form
(Kabsch/Umeyama via SVD).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig
from stereo_lightning.studio.model_cloud import ModelCloud


@dataclass(frozen=True)
class ICPParams:
    trim: float = 0.9  # fraction of the closest pairs kept each iteration
    max_iterations: int = 30
    tolerance_m: float = 5e-4  # stop when the translation moves less than this…
    tolerance_rad: float = 5e-5  # …and the rotation turns less than this
    visibility_rounds: int = 2  # re-select the camera-facing model surfaces at most this often
    max_acceleration: float = 16.0  # Besl–McKay: at most this multiple of the plain step…
    alignment_cosine: float = 0.9  # …while successive steps are this well aligned
    radius_m: float = 5.0  # a radian of rotation weighs like this many metres in that test
    # Translation only: the fallback where a free fit turns implausibly, and a receiver
    # rendered at its nominal attitude.
    fixed_rotation: bool = False

    def __post_init__(self):
        if not 0 < self.trim <= 1:
            raise ValueError(f"trim must be in (0, 1], not {self.trim}")
        if self.max_iterations < 1 or self.visibility_rounds < 1:
            raise ValueError("max_iterations and visibility_rounds must be at least 1")


@dataclass(frozen=True)
class SearchParams:
    """``translation_search``'s grid of starts and its cheap translation-only ICP there."""

    depth_offsets_m: tuple[float, ...] = (0.0, 1.5, 3.0, 4.5, 6.0)  # behind the guess, along +X
    lateral_offsets_m: tuple[float, ...] = (-1.5, 0.0, 1.5)  # beside it, along Y
    iterations: int = 10
    visibility_rounds: int = 1
    trim: float = 0.8
    sample: int = 200  # sensed points
    model_sample: int = 3000  # model points
    seed: int = 0


@dataclass(frozen=True)
class ICPResult:
    rotation: np.ndarray  # (3, 3) body → world
    translation: np.ndarray  # (3,) world position of the body origin (the reference point)
    iterations: int
    rms_m: float  # RMS distance of the kept pairs at the end
    kept: int  # pairs kept in the last iteration


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising Σ‖R·source + t − target‖² (Kabsch, reflection-safe)."""
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    covariance = (source - source_mean).T @ (target - target_mean)
    u, _, vt = np.linalg.svd(covariance)
    sign = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
    return rotation, target_mean - rotation @ source_mean


def facing(model: ModelCloud, rotation, translation, viewpoint) -> np.ndarray:
    """Which model points face the viewpoint (a world point) at the pose."""
    world_points = model.points @ rotation.T + translation
    world_normals = model.normals @ rotation.T
    return np.einsum("ij,ij->i", world_normals, np.asarray(viewpoint) - world_points) > 0


def visible(
    model: ModelCloud,
    rotation,
    translation,
    viewpoint,
    rig: StereoRig | None = None,
    cell_rad: float = 0.004,
    depth_tolerance_m: float = 0.3,
    masks: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Which model points the viewpoint sees at the pose: facing it, and not hidden behind a
    nearer surface (a z-buffer over cells of ``cell_rad`` of view angle, a couple of pixels of
    the 320-px rig: coarse enough that every cell holds model points, fine enough to keep
    the tail behind the wing apart from the wing). With the rig, points outside either image
    (a receiver cut by the frame's edge) are not seen either: stereo gives them no depth; nor,
    with ``masks`` (left, right: the pixels a static occluder covers, the boom), are points
    that land on them in either image (the sensed cloud drops those pixels too)."""
    world = model.points @ rotation.T + translation
    rays = world - np.asarray(viewpoint)
    front = facing(model, rotation, translation, viewpoint) & (rays[:, 0] > 0)
    if rig is not None:
        front &= rig.in_image(world, LEFT) & rig.in_image(world, RIGHT)
    depth = np.linalg.norm(rays, axis=1)
    # Angles about the viewing axis (+X): bins of the normalised image-plane coordinates.
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.floor(rays[:, 1] / rays[:, 0] / cell_rad)
        v = np.floor(rays[:, 2] / rays[:, 0] / cell_rad)
    seen = front.copy()
    if not front.any():
        return seen
    # A dense z-buffer over the cells the front-facing points occupy.
    u, v = u[front].astype(np.int64), v[front].astype(np.int64)
    u, v = u - u.min(), v - v.min()
    cell = u * (v.max() + 1) + v
    nearest = np.full(cell.max() + 1, np.inf)
    np.minimum.at(nearest, cell, depth[front])
    seen[front] = depth[front] <= nearest[cell] + depth_tolerance_m
    if masks is not None and rig is not None and seen.any():
        index = np.flatnonzero(seen)
        for side, mask in zip((LEFT, RIGHT), masks, strict=True):
            pixels, _ = rig.project(world[index], side)
            col = np.clip(np.floor(pixels[:, 0]).astype(np.int64), 0, rig.width - 1)
            row = np.clip(np.floor(pixels[:, 1]).astype(np.int64), 0, rig.height - 1)
            index = index[~mask[row, col]]
        seen[:] = False
        seen[index] = True
    return seen


def centroid_guess(
    sensed: np.ndarray,
    model: ModelCloud,
    viewpoint,
    rig: StereoRig | None = None,
    masks: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Initial translation: move the centroid of the model surfaces the camera would see onto
    the sensed cloud's centroid (rotation: the receiver's nominal attitude, the identity).

    Only a start: stereo finds matches at edges and texture and none on large plain panels
    (the tops of the wings), so the sensed density follows the texture, not the area, and the
    centroids can lie metres apart along the line of sight; ``translation_search`` follows.
    The visible surfaces depend on where the model is, so the guess is refined twice.
    """
    centre = sensed.mean(axis=0)
    translation = centre
    for _ in range(2):
        seen = visible(model, np.eye(3), translation, viewpoint, rig, masks=masks)
        # Sensed points are spread evenly in the image, so they weigh surfaces by their
        # projected area: weigh the model's the same way (by the cosine to the line of sight).
        rays = np.asarray(viewpoint) - (model.points + translation)
        cosine = np.einsum("ij,ij->i", model.normals, rays) / np.linalg.norm(rays, axis=1)
        weights = np.where(seen, cosine, 0.0)
        if weights.sum() <= 0:
            return centre
        translation = centre - (weights[:, None] * model.points).sum(axis=0) / weights.sum()
    return translation


def translation_search(
    sensed: np.ndarray,
    model: ModelCloud,
    translation: np.ndarray,
    viewpoint,
    rig: StereoRig | None = None,
    masks: tuple[np.ndarray, np.ndarray] | None = None,
    search: SearchParams = SearchParams(),
) -> list[tuple[float, np.ndarray]]:
    """Translation-only ICP (the receiver's nominal attitude) from a grid of starts around
    the guess; returns (score, translation) best first, scored by the trimmed mean
    nearest-point distance.

    The centroid guess lands short: stereo finds points where the texture is, crowded on the
    nose, canopy and engines, while the model's visible surfaces include the plain wings, so
    the guess falls 0–3 m (up to 5 m with the boom) too far forward along the receiver's own
    axis (world +X at the nominal attitude, *not* the line of sight, which for a receiver
    well below the camera dips 30°), and up to 1.6 m aside. ICP started in front of the
    receiver locks into false fits; started up to ~4 m behind it, it comes forward onto the
    true pose. So the starts lie behind the guess along +X (``depth_offsets_m``) and beside
    it along Y (``lateral_offsets_m``). Rotation stays fixed: the receiver turns by a few
    degrees at most, and three degrees of freedom settle in a few cheap iterations (a step
    is a mean) on a subsample; the full ICP then starts from the best. Measured on 40 pairs
    of cnn-12-20-bg-rot-small with a 1000-point sensed cloud: no pair left in a wrong basin
    (RMSE 15.3 cm, against 14.8 cm for ICP started at the true pose; 19.6 cm with the
    earlier depth-only search along the line of sight, 15.7 cm with this grid along it);
    with the boom 53 cm (was 197; 134 along the line of sight). 200 sensed and 3000 model
    points, 10 iterations: the search takes ~60 ms of CPU (300/4000/15: 14.9 cm, +60 ms).
    """
    rng = np.random.default_rng(search.seed)
    if len(sensed) > search.sample:
        sensed = sensed[rng.choice(len(sensed), search.sample, replace=False)]
    if len(model.points) > search.model_sample:
        pick = rng.choice(len(model.points), search.model_sample, replace=False)
        model = ModelCloud(model.points[pick], model.normals[pick])
    depth_axis, across = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    kept_count = max(1, round(search.trim * len(sensed)))
    settled = []
    for depth in search.depth_offsets_m:
        for lateral in search.lateral_offsets_m:
            candidate = translation + depth * depth_axis + lateral * across
            for _ in range(search.visibility_rounds):
                seen = visible(model, np.eye(3), candidate, viewpoint, rig, masks=masks)
                model_points = model.points[seen] if seen.sum() >= 3 else model.points
                tree = cKDTree(model_points)
                for _ in range(search.iterations + 1):
                    distance, index = tree.query(sensed - candidate, workers=1)
                    kept = np.argpartition(distance, kept_count - 1)[:kept_count]
                    step = (sensed[kept] - candidate - model_points[index[kept]]).mean(axis=0)
                    candidate = candidate + step
                    if np.linalg.norm(step) < 1e-3:
                        break
            distance, _ = tree.query(sensed - candidate, workers=1)
            score = float(np.mean(np.partition(distance, kept_count - 1)[:kept_count]))
            settled.append((score, candidate))
    settled.sort(key=lambda pair: pair[0])
    return settled


def _rotation_power(rotation: np.ndarray, power: float) -> np.ndarray:
    """R^power: the same axis, the angle scaled (Rodrigues)."""
    vector = power * _rotation_vector(rotation)
    theta = float(np.linalg.norm(vector))
    if theta < 1e-12:
        return np.eye(3)
    x, y, z = vector / theta
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * (k @ k)


def icp(
    sensed: np.ndarray,
    model: ModelCloud,
    initial_translation: np.ndarray,
    viewpoint,
    params: ICPParams = ICPParams(),
    initial_rotation: np.ndarray | None = None,
    rig: StereoRig | None = None,
    masks: tuple[np.ndarray, np.ndarray] | None = None,
) -> ICPResult:
    """Align the model onto the sensed cloud; the result maps body → world.

    Point-to-point ICP converges linearly, and slowly where the cloud constrains a direction
    weakly: a receiver seen nose-on is one-sided and most of its surfaces run along the line
    of sight, so plain ICP creeps in depth a few centimetres an iteration and stops half a
    metre short. Besl and McKay's remedy (their ICP paper, 1992, "accelerated ICP"): while
    successive steps point the same way, take a multiple of the step (doubling, at most
    ``params.max_acceleration``), and fall back to the plain step when the trimmed RMS rises.
    ``params.fixed_rotation``: translation only (the fallback when the free fit turns
    implausibly).
    """
    if len(sensed) < 3:
        raise ValueError(f"ICP needs at least 3 sensed points, got {len(sensed)}")
    rotation = np.eye(3) if initial_rotation is None else np.asarray(initial_rotation, float)
    translation = np.asarray(initial_translation, dtype=float).copy()
    keep_count = max(3, round(params.trim * len(sensed)))
    iterations, rms, selection = 0, float("nan"), None
    for _ in range(params.visibility_rounds):
        seen = visible(model, rotation, translation, viewpoint, rig, masks=masks)
        if not seen.any():
            seen = np.ones(len(model.points), dtype=bool)
        if selection is not None and np.array_equal(seen, selection):
            break  # the same surfaces as last round: converged already
        selection = seen
        model_points = model.points[seen]
        tree = cKDTree(model_points)
        factor, previous = 1.0, None  # acceleration; (rms, pose, plain step, direction) before
        for _ in range(params.max_iterations):
            iterations += 1
            body = (sensed - translation) @ rotation  # sensed points in the body frame
            distance, index = tree.query(body, workers=1)
            kept = np.argpartition(distance, keep_count - 1)[:keep_count]
            rms = float(np.sqrt(np.mean(distance[kept] ** 2)))
            if previous is not None and factor > 1 and rms > previous[0]:
                # The extrapolated step overshot: back to the last pose, take its plain step.
                rms, rotation, translation, step_rotation, step_translation, _ = previous
                factor, direction = 1.0, None
            else:
                if params.fixed_rotation:
                    step_rotation = np.eye(3)
                    step_translation = (body[kept] - model_points[index[kept]]).mean(axis=0)
                else:
                    step_rotation, step_translation = rigid_fit(
                        model_points[index[kept]], body[kept]
                    )
                direction = np.concatenate(
                    [rotation @ step_translation, params.radius_m * _rotation_vector(step_rotation)]
                )
                if previous is not None and previous[5] is not None:
                    cosine = (
                        direction
                        @ previous[5]
                        / (np.linalg.norm(direction) * np.linalg.norm(previous[5]) + 1e-300)
                    )
                    aligned = cosine > params.alignment_cosine
                    factor = min(2 * factor, params.max_acceleration) if aligned else 1.0
                previous = (rms, rotation, translation, step_rotation, step_translation, direction)
            angle = np.arccos(np.clip((np.trace(step_rotation) - 1) / 2, -1.0, 1.0))
            if (
                np.linalg.norm(step_translation) < params.tolerance_m
                and angle < params.tolerance_rad
            ):
                break
            # body ≈ R_s·m + t_s, so world = R·(R_s·m + t_s) + t.
            translation = rotation @ (factor * step_translation) + translation
            rotation = rotation @ _rotation_power(step_rotation, factor)
    return ICPResult(rotation, translation, iterations, rms, keep_count)


def _rotation_vector(rotation: np.ndarray) -> np.ndarray:
    angle = np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array(
        [
            rotation[2, 1] - rotation[1, 2],
            rotation[0, 2] - rotation[2, 0],
            rotation[1, 0] - rotation[0, 1],
        ]
    ) / (2 * np.sin(angle))
    return angle * axis


def downsample(model: ModelCloud, voxel_m: float) -> ModelCloud:
    """One model point per voxel of ``voxel_m`` and normal octant (so both faces of a thin
    wing survive): ICP's cost follows the model's size, its accuracy the voxel far less."""
    if voxel_m <= 0:
        return model
    key = np.hstack([np.floor(model.points / voxel_m), model.normals > 0]).astype(np.int64)
    _, index = np.unique(key, axis=0, return_index=True)
    index.sort()
    return ModelCloud(model.points[index], model.normals[index])

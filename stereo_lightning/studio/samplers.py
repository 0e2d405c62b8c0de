"""Where the subject goes: the sphere grid of thesis 2.2.1 and the single positions of 3.2.1.

Visibility is decided geometrically, from the rig alone (no rendering): a sphere must lie wholly
inside both images; the receiver must have the majority of its key points (and at least one on
each wing and one on the body) inside both images, with the sample's rotation applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_lightning.studio import seeding
from stereo_lightning.studio.camera import SIDES, StereoRig, rotation_matrix
from stereo_lightning.studio.config import ConfigError, SphereGridConfig, StudioConfig

# Candidates drawn per round of rejection sampling, and rounds before giving up: a config whose
# visible region is this rare is a config mistake, not bad luck.
_BATCH = 64
_MAX_ROUNDS = 200

# Which receiver key points stand for which part (names of aircraft.key_points()).
RECEIVER_GROUPS = {
    "left_wing": ("left_wingtip", "left_mid_wing"),
    "right_wing": ("right_wingtip", "right_mid_wing"),
    "body": ("nose", "fuselage_centre", "tail"),
}


class SamplingError(ConfigError):
    """No visible position can be found for a config: the rig and the ranges disagree."""


@dataclass(frozen=True)
class ReceiverOutline:
    """Key points of the receiver in its body frame (reference point at the origin) and which
    of them belong to each wing and to the body."""

    points: np.ndarray  # (N, 3)
    groups: tuple[np.ndarray, ...]  # one boolean mask over the N points per required part

    @classmethod
    def from_key_points(cls, named: dict[str, np.ndarray], scale: float = 1.0) -> ReceiverOutline:
        names = list(named)
        points = scale * np.array([named[name] for name in names], dtype=float)
        groups = []
        for part, members in RECEIVER_GROUPS.items():
            mask = np.array([name in members for name in names])
            if not mask.any():
                raise ValueError(f"key points lack every point of the {part}: {names}")
            groups.append(mask)
        return cls(points, tuple(groups))

    @property
    def radius(self) -> float:
        return float(np.linalg.norm(self.points, axis=1).max())


def procedural_receiver_outline(scale: float = 1.0, family: str = "a10") -> ReceiverOutline:
    """The outline of a procedural family (stereo_lightning/studio/receivers.py); an imported
    model is taken to share the A-10's (its config rotation/scale bring it to the same pose
    and size), scaled by ``receiver.scale``."""
    from stereo_lightning.studio.receivers import family as receiver_family

    return ReceiverOutline.from_key_points(dict(receiver_family(family).key_points), scale)


class Visibility:
    """Decides, for many candidate placements at once, whether the subject is usable."""

    margin_m: float  # how far the reference point may lie outside the view and still pass

    def visible(self, positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """positions (M, 3), rotation matrices (M, 3, 3) or (3, 3) -> bool (M,)."""
        raise NotImplementedError


class SphereVisibility(Visibility):
    def __init__(self, rig: StereoRig, radius_m: float):
        self.rig, self.radius_m, self.margin_m = rig, radius_m, 0.0

    def visible(self, positions, rotations=None):
        return self.rig.sphere_fully_visible(np.asarray(positions, dtype=float), self.radius_m)


class ReceiverVisibility(Visibility):
    """The thesis's rule: "the majority of the aircraft (at least parts of both wings and the
    body)" in view, in both cameras: more than half of the key points inside each image, and at
    least one key point of each wing and of the body among them."""

    def __init__(self, rig: StereoRig, outline: ReceiverOutline):
        self.rig, self.outline, self.margin_m = rig, outline, outline.radius

    def visible(self, positions, rotations):
        positions = np.asarray(positions, dtype=float)
        rotations = np.broadcast_to(rotations, (len(positions), 3, 3))
        # (M, N, 3): every key point of every candidate in the world frame.
        world = positions[:, None, :] + np.einsum("mij,nj->mni", rotations, self.outline.points)
        ok = np.ones(len(positions), dtype=bool)
        for side in SIDES:
            inside = self.rig.in_image(world, side)
            ok &= inside.sum(axis=1) * 2 > inside.shape[1]
            for group in self.outline.groups:
                ok &= inside[:, group].any(axis=1)
        return ok


def visibility_for(config: StudioConfig, rig: StereoRig, family: str = "a10") -> Visibility:
    if config.scene.subject == "sphere":
        return SphereVisibility(rig, config.scene.sphere_radius_m)
    scale = config.scene.receiver.scale
    return ReceiverVisibility(rig, procedural_receiver_outline(scale, family))


# ---------------------------------------------------------------------------------------------
# Sphere grid (thesis 2.2.1)


def sphere_grid(rig: StereoRig, grid: SphereGridConfig, radius_m: float) -> np.ndarray:
    """Sphere centres (N, 3) in sweep order: x planes from near to far; on each plane start at
    the bottom-right whole-metre point where the sphere is wholly visible in both cameras, step
    by ``step_m`` from right to left (+Y is left), then from bottom to top."""
    visibility = SphereVisibility(rig, radius_m)
    count = int(np.floor((grid.x_stop_m - grid.x_start_m) / grid.step_m + 1e-9)) + 1
    centres = []
    for x in grid.x_start_m + grid.step_m * np.arange(count):
        # Whole-metre candidates covering the view of both cameras at this depth.
        reach = np.ceil(x * np.tan(np.radians(rig.hfov_deg) / 2) + rig.baseline_m) + 1
        ys = np.arange(-reach, reach + 1)
        zs = np.arange(-reach, reach + 1)
        yy, zz = np.meshgrid(ys, zs)
        plane = np.stack([np.full(yy.shape, x), yy, zz], axis=-1).reshape(-1, 3)
        visible = visibility.visible(plane).reshape(yy.shape)
        if not visible.any():
            continue
        y_start = ys[visible.any(axis=0)].min()
        z_start = zs[visible.any(axis=1)].min()
        on_grid = ((yy - y_start) % grid.step_m == 0) & ((zz - z_start) % grid.step_m == 0)
        keep = (visible & on_grid).reshape(-1)
        # meshgrid rows are z (bottom to top), columns y (right to left): C order is the sweep.
        centres.append(plane[keep])
    if not centres:
        raise SamplingError(
            f"sampling.sphere_grid: the sphere is never wholly visible between x = "
            f"{grid.x_start_m} and {grid.x_stop_m} m"
        )
    return np.concatenate(centres)


# ---------------------------------------------------------------------------------------------
# Single positions (thesis 3.2.1) and rotational noise


def sample_rotation(seed: int, index: int, noise_deg: float) -> np.ndarray:
    """(roll, pitch, yaw) in degrees, each U[−v, +v]; all zero when v is 0."""
    if noise_deg <= 0:
        return np.zeros(3)
    return seeding.generator(seed, index, seeding.ROTATION).uniform(-noise_deg, noise_deg, 3)


def lateral_box(rig: StereoRig, x_m: float, margin_m: float) -> tuple[float, float]:
    """Half-widths (Y, Z) of a box at depth x that holds every placement either camera can see,
    widened by how far the subject reaches from its reference point."""
    half_y = x_m * np.tan(np.radians(rig.hfov_deg) / 2) + rig.baseline_m / 2 + margin_m
    half_z = x_m * np.tan(np.radians(rig.vfov_deg) / 2) + margin_m
    return float(half_y), float(half_z)


def sample_visible_yz(
    rng: np.random.Generator,
    x_m: float,
    rotation: np.ndarray,
    rig: StereoRig,
    visibility: Visibility,
) -> np.ndarray | None:
    """Y, Z uniform over the lateral box at depth x, rejected until visible: the accepted
    (Y, Z) is uniform over the visible region at that depth. None if the rounds run out."""
    half_y, half_z = lateral_box(rig, x_m, visibility.margin_m)
    for _ in range(_MAX_ROUNDS):
        yz = rng.uniform((-half_y, -half_z), (half_y, half_z), size=(_BATCH, 2))
        candidates = np.column_stack([np.full(_BATCH, x_m), yz])
        accepted = np.flatnonzero(visibility.visible(candidates, rotation))
        if accepted.size:
            return candidates[accepted[0]]
    return None


def sample_single_position(
    seed: int,
    index: int,
    x_range_m: tuple[float, float],
    rotation_deg: np.ndarray,
    rig: StereoRig,
    visibility: Visibility,
) -> np.ndarray:
    """X uniform over the range (drawn once, so its marginal stays exactly uniform); then Y, Z
    by rejection at that X. Y and Z come out peaked at 0, since the visible area grows with X."""
    rng = seeding.generator(seed, index, seeding.POSITION)
    x = rng.uniform(*x_range_m)
    position = sample_visible_yz(rng, x, rotation_matrix(*rotation_deg), rig, visibility)
    if position is None:
        raise SamplingError(
            f"sampling.x_range_m: no visible placement found at x = {x:.2f} m "
            f"(sample {index}); the subject does not fit the view there"
        )
    return position

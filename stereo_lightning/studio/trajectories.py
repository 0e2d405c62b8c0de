"""Four-frame receiver trajectories of thesis 4.2.2.

Per sequence: pick a visible final-position seed Pω; start behind it at P0 = Pω + offset;
draw v0 uniform in the thesis's box and a constant a0 with x ~ N(0, 0.4), y = 0,
z ~ N(0, 0.1); frame t is at Pt = a0·t² + v0·t + P0. Every frame must be visible (same rule as
single positions); otherwise the whole sequence is drawn again. The label of a sequence is its
4th frame's position (Pω only seeds the construction; the aircraft does not end there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_lightning.studio import seeding
from stereo_lightning.studio.camera import StereoRig, rotation_matrix
from stereo_lightning.studio.samplers import SamplingError, Visibility, sample_visible_yz

V0_LOW = np.array([-1.0, 0.025, 0.0625])  # m/s
V0_HIGH = np.array([-0.25, 0.1, 0.25])
A0_SIGMA = np.array([0.4, 0.0, 0.1])  # m/s², zero mean; no lateral acceleration
_MAX_TRIES = 1000


@dataclass(frozen=True)
class TrajectoryVariant:
    name: str
    offset_m: tuple[float, float, float]  # P0 − Pω
    times_s: tuple[float, ...]
    omega_x_range_m: tuple[float, float] | None  # x of Pω; None: derived from the config range

    def omega_x_range(self, x_range_m: tuple[float, float]) -> tuple[float, float]:
        """The 12–20 m variant fixes x of Pω to [12, 15] (thesis). The 12–50 m variant does not
        say; we keep P0 inside the configured range: x of Pω in [min, max − 13]."""
        if self.omega_x_range_m is not None:
            return self.omega_x_range_m
        low, high = x_range_m
        return low, max(low, high - self.offset_m[0])


VARIANTS = {
    "12-50": TrajectoryVariant("12-50", (13.0, 0.0, 0.0), (0.0, 1.0, 2.0, 3.0), None),
    "12-20": TrajectoryVariant("12-20", (3.0, 0.0, 0.0), (0.0, 0.25, 0.5, 0.75), (12.0, 15.0)),
}


@dataclass(frozen=True)
class Trajectory:
    times_s: np.ndarray  # (T,)
    positions: np.ndarray  # (T, 3)
    omega: np.ndarray  # Pω
    v0: np.ndarray
    a0: np.ndarray

    @property
    def label(self) -> np.ndarray:
        return self.positions[-1]


def positions_at(times_s, p0, v0, a0) -> np.ndarray:
    """Pt = a0·t² + v0·t + P0 (the thesis's formula, without the ½ of constant acceleration)."""
    t = np.asarray(times_s, dtype=float)[:, None]
    return a0 * t**2 + v0 * t + p0


def sample_trajectory(
    seed: int,
    index: int,
    variant: TrajectoryVariant,
    x_range_m: tuple[float, float],
    rotation_deg: np.ndarray,
    rig: StereoRig,
    visibility: Visibility,
) -> Trajectory:
    rng = seeding.generator(seed, index, seeding.TRAJECTORY)
    rotation = rotation_matrix(*rotation_deg)
    x_low, x_high = variant.omega_x_range(x_range_m)
    for _ in range(_MAX_TRIES):
        x_omega = rng.uniform(x_low, x_high)
        omega = sample_visible_yz(rng, x_omega, rotation, rig, visibility)
        if omega is None:
            continue
        v0 = rng.uniform(V0_LOW, V0_HIGH)
        a0 = rng.normal(0.0, 1.0, 3) * A0_SIGMA
        positions = positions_at(variant.times_s, omega + np.asarray(variant.offset_m), v0, a0)
        if visibility.visible(positions, rotation).all():
            return Trajectory(np.asarray(variant.times_s), positions, omega, v0, a0)
    raise SamplingError(
        f"sampling.trajectory.variant: no sequence with every frame visible found for sequence "
        f"{index} ({variant.name}, Pω x in [{x_low}, {x_high}] m)"
    )

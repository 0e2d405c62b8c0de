"""Calibration error: where the right camera truly is, against the rig everyone assumes.

A real stereo rig drifts after calibration. At f = 160 px and B = 2 m one pixel of disparity is
45 cm at 12 m, so a few hundredths of a degree of relative yaw already bias the depth. The
studio can render that: the *nominal* rig (``StereoRig`` without an error; what SGBM and the
networks assume) stays as it is, and the *true* right camera

- turns by (roll, pitch, yaw) degrees about the world axes X (forward), Y (left), Z (up),
  through its own centre, composed as everywhere in the project (R = Rz(yaw) Ry(pitch)
  Rx(roll), docs/reference/data-format.md);
- sits at the left camera's centre plus ``baseline_scale`` times the nominal offset, so the
  true baseline is ``baseline_scale · B`` and the left camera is the reference.

The error is the config's fixed part (``camera.right_error``) plus, per sequence, a uniform
draw within ± ``camera.right_error.per_sequence`` half-widths, seeded by (dataset seed,
sequence, "rig_error"): one calibration per sequence, reproducible from the card alone
(``error_for_sequence(card config, seed, sequence_id)``), and written into the manifest's
``right_*_error_deg`` and ``baseline_scale`` columns.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from stereo_lightning.rotations import euler_to_matrix
from stereo_lightning.studio import seeding

ANGLES = ("roll_deg", "pitch_deg", "yaw_deg")
MANIFEST_COLUMNS = (
    "right_roll_error_deg",
    "right_pitch_error_deg",
    "right_yaw_error_deg",
    "baseline_scale",
)


@dataclass(frozen=True)
class RightCameraError:
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    baseline_scale: float = 1.0

    @property
    def is_nominal(self) -> bool:
        return self.values() == RightCameraError().values()  # a subclass's extras aside

    def rotation(self) -> np.ndarray:
        """The world-frame turn applied to the nominal right camera's orientation."""
        return euler_to_matrix((self.roll_deg, self.pitch_deg, self.yaw_deg))

    def values(self) -> tuple[float, float, float, float]:
        """In the order of ``MANIFEST_COLUMNS``."""
        return (self.roll_deg, self.pitch_deg, self.yaw_deg, self.baseline_scale)

    @classmethod
    def from_values(cls, values) -> RightCameraError:
        roll, pitch, yaw, scale = (float(v) for v in values)
        return cls(roll, pitch, yaw, scale)

    def card(self) -> dict:
        return {"roll_deg": self.roll_deg, "pitch_deg": self.pitch_deg,
                "yaw_deg": self.yaw_deg, "baseline_scale": self.baseline_scale}  # fmt: skip


def error_for_sequence(right_error, seed: int, sequence_id: int) -> RightCameraError:
    """The true right camera's error for one sequence: the fixed part plus the seeded draw.

    ``right_error``: the config's ``camera.right_error`` (a RightErrorConfig or its plain
    dict, as the card stores it)."""
    plain = right_error if isinstance(right_error, dict) else _plain(right_error)
    spread = plain.get("per_sequence") or {}
    widths = np.array([float(spread.get(name, 0.0)) for name in (*ANGLES, "baseline_scale")])
    fixed = np.array([float(plain.get(name, 0.0)) for name in ANGLES]
                     + [float(plain.get("baseline_scale", 1.0))])  # fmt: skip
    if widths.any():
        generator = seeding.generator(seed, sequence_id, seeding.RIG_ERROR)
        fixed = fixed + generator.uniform(-1.0, 1.0, size=4) * widths
    return RightCameraError.from_values(fixed)


def _plain(config) -> dict:
    return asdict(config)

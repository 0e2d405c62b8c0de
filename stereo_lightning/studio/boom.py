"""The tanker's refuelling boom as pure data (no bpy), in the world frame of docs/thesis.md §1.

Static, mounted midway between the cameras just below them, and reaching aft and down into the
view: a fairing tube, a thinner telescoping tube ending in a nozzle, and two ruddevators in a V
near the fairing's aft end. The KC-135's boom is about 0.5 m thick and works 20–40° below the
horizon; this one is pitched 15° down so that, with the 90° × 59° field of view, it crosses the
lower middle of both images and hides part of a receiver that sits low or close (12–20 m aft).
The cameras are 1 m to each side of it, so each sees it from a different side: it occludes
different parts of the receiver in the left and right images.
"""

from __future__ import annotations

import numpy as np

from stereo_lightning.studio.aircraft import Part

PITCH_DEG = 15.0  # below the horizon
ROOT_M = (0.6, 0.0, -0.45)  # fairing's fore end: aft of and below the cameras' midpoint
FAIRING_LENGTH_M = 6.5
TUBE_LENGTH_M = 3.5
NOZZLE_LENGTH_M = 0.5

BOOM_GREY = (0.55, 0.56, 0.57)
NOZZLE_DARK = (0.12, 0.12, 0.12)


def _along(distance_m: float) -> np.ndarray:
    """The point `distance_m` along the boom's axis from its root."""
    pitch = np.radians(PITCH_DEG)
    return np.asarray(ROOT_M) + distance_m * np.array([np.cos(pitch), 0.0, -np.sin(pitch)])


def boom_parts() -> tuple[Part, ...]:
    # Pitch +θ about +Y turns the local +X axis to (cos θ, 0, −sin θ): aft and down.
    axis = (0.0, PITCH_DEG, 0.0)
    tube_start = FAIRING_LENGTH_M - 0.4  # the tube slides out of the fairing
    parts = [
        Part(
            "boom_fairing",
            "cylinder_x",
            tuple(_along(FAIRING_LENGTH_M / 2)),
            (FAIRING_LENGTH_M, 0.55, 0.55),
            BOOM_GREY,
            rotation_deg=axis,
            taper=0.8,
        ),
        Part(
            "boom_tube",
            "cylinder_x",
            tuple(_along(tube_start + TUBE_LENGTH_M / 2)),
            (TUBE_LENGTH_M, 0.28, 0.28),
            BOOM_GREY,
            rotation_deg=axis,
        ),
        Part(
            "boom_nozzle",
            "cylinder_x",
            tuple(_along(tube_start + TUBE_LENGTH_M + NOZZLE_LENGTH_M / 2)),
            (NOZZLE_LENGTH_M, 0.32, 0.32),
            NOZZLE_DARK,
            rotation_deg=axis,
            taper=0.5,
        ),
    ]
    # Ruddevators: a V opening upwards, each panel 40° above the horizontal.
    hinge = _along(FAIRING_LENGTH_M - 1.2)
    span = 1.9
    for side, sign in (("left", 1.0), ("right", -1.0)):
        dihedral = np.radians(40.0)
        centre = hinge + np.array(
            [0.0, sign * span / 2 * np.cos(dihedral), span / 2 * np.sin(dihedral)]
        )
        # Local +y (the panel's span) rolled up by 40°; the right panel mirrors the left
        # by turning it 180° about the span's normal first.
        roll = 40.0 if sign > 0 else 180.0 - 40.0
        parts.append(
            Part(
                f"ruddevator_{side}",
                "tapered_slab",
                tuple(centre),
                (0.9, span, 0.08),
                BOOM_GREY,
                rotation_deg=(roll, PITCH_DEG, 0.0),
                taper=0.6,
                sweep=0.35,
            )
        )
    return tuple(parts)


def nozzle_tip() -> np.ndarray:
    """The boom's aftmost point, world frame."""
    return _along(FAIRING_LENGTH_M - 0.4 + TUBE_LENGTH_M + NOZZLE_LENGTH_M)

"""Procedural receiver families: the A-10-class of aircraft.py and two more, built from parts.

Every family is pure data in the body frame of docs/reference/data-format.md (+X aft, the
nose facing the tanker at −X; +Y left; +Z up; metres) and follows one rule for its **label
point**: the centre of its axis-aligned bounding box at rest, which is the origin of its frame
(the parts are shifted so). Each has the key points the visibility sampler needs (``nose``,
``fuselage_centre``, ``tail``, both ``*_wingtip`` and ``*_mid_wing``; stereo_lightning/studio/
samplers.py), and its model cloud is sampled from the same meshes the renderer builds.

- ``a10``: the A-10-class of stereo_lightning/studio/aircraft.py (16.3 m long, 17.5 m span,
  low straight wing, twin engines on the rear fuselage, twin fins).
- ``fighter``: a single-engine, single-fin fighter of the F-16's size (15.0 m long, 10.0 m
  span, mid-mounted swept wing, one nozzle).
- ``transport``: a high-wing twin-turboprop transport (20.6 m long, 25.0 m span, engines under
  the wing, upswept tail, one fin and a low tailplane).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from stereo_lightning.studio import aircraft, seeding
from stereo_lightning.studio.aircraft import CANOPY_TINT, HULL_GREY, INTAKE_DARK, LIGHT_GREY, Part
from stereo_lightning.studio.config import FAMILY_NAMES, PROCEDURAL

DEFAULT_FAMILY = "a10"
FIGHTER_GREY = (0.30, 0.33, 0.36)
TRANSPORT_GREY = (0.27, 0.30, 0.27)  # a green-grey transport scheme


@dataclass(frozen=True)
class Family:
    name: str
    parts: tuple[Part, ...]  # body frame, bounding box centred on the origin
    key_points: MappingProxyType  # name → (3,) body-frame point

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        vertices = np.concatenate([part.mesh()[0] for part in self.parts])
        return vertices.min(axis=0), vertices.max(axis=0)

    @property
    def size_m(self) -> np.ndarray:
        lo, hi = self.bounding_box()
        return hi - lo


def _centred(name: str, parts, points: dict) -> Family:
    """Shift a design (nose at x = 0) so that its bounding box is centred on the origin."""
    vertices = np.concatenate([part.mesh()[0] for part in parts])
    reference = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    shifted = tuple(part.shifted(-reference) for part in parts)
    named = {k: np.asarray(v, dtype=float) - reference for k, v in points.items()}
    return Family(name, shifted, MappingProxyType(named))


@dataclass(frozen=True)
class Surface:
    """A tapered lifting surface in the design frame: its root's leading edge at ``le`` (x),
    ``root`` out from the centreline (y for a wing, z for a fin), at height (or side) ``at``."""

    le: float
    root: float
    at: float
    chord: float
    span: float  # of one half (a wing) or of the whole fin
    thickness: float
    taper: float
    sweep: float

    def wing(self, prefix: str, colour) -> tuple[list[Part], dict]:
        """Left and right halves (the right is the left turned 180° about X), and the tip and
        mid-span key points of each."""
        centre_y, x = self.root + self.span / 2, self.le + self.chord / 2
        size = (self.chord, self.span, self.thickness)
        parts = [
            Part(
                f"{prefix}_{side}",
                "tapered_slab",
                (x, sign * centre_y, self.at),
                size,
                colour,
                rotation_deg=rotation,
                taper=self.taper,
                sweep=self.sweep,
            )
            for side, sign, rotation in (("left", 1, (0.0, 0, 0)), ("right", -1, (180.0, 0, 0)))
        ]
        mid_x = self.le + self.sweep / 2 + self.chord * (1 + self.taper) / 4
        tip_x = self.le + self.sweep + self.chord * self.taper / 2
        tip_y = self.root + self.span
        points = {
            "left_wingtip": (tip_x, tip_y, self.at),
            "right_wingtip": (tip_x, -tip_y, self.at),
            "left_mid_wing": (mid_x, centre_y, self.at),
            "right_mid_wing": (mid_x, -centre_y, self.at),
        }
        return parts, points

    def fin(self, colour) -> tuple[Part, tuple[float, float, float]]:
        """One fin on the centreline (a slab turned 90° about X: its tip points up), and the
        centre of its tip."""
        centre = (self.le + self.chord / 2, 0.0, self.root + self.span / 2)
        part = Part(
            "fin",
            "tapered_slab",
            centre,
            (self.chord, self.span, self.thickness),
            colour,
            rotation_deg=(90.0, 0.0, 0.0),
            taper=self.taper,
            sweep=self.sweep,
        )
        top = (self.le + self.sweep + self.chord * self.taper / 2, 0.0, self.root + self.span)
        return part, top


def _both_sides(parts: list[Part]) -> list[Part]:
    """Each part of the left side (+Y, named without its side) and its mirror image across the
    centreline, side by side: the left ones, then the right ones."""
    return [
        replace(part, name=f"{part.name}_{side}", centre=(x, sign * y, z))
        for side, sign in (("left", 1.0), ("right", -1.0))
        for part in parts
        for x, y, z in [part.centre]
    ]


def _fighter() -> Family:
    # Wing: 4.6 m root chord from x 6.2, 40° leading-edge sweep, tips 4.98 m out (10.0 m span).
    wing, wing_points = Surface(6.2, 0.75, 0.0, 4.6, 4.23, 0.22, 0.25, 3.5).wing(
        "wing", FIGHTER_GREY
    )
    tail, _ = Surface(12.25, 0.7, 0.0, 2.3, 2.0, 0.12, 0.4, 1.3).wing("stabiliser", FIGHTER_GREY)
    fin, fin_top = Surface(11.0, 0.7, 0.0, 3.4, 3.0, 0.14, 0.4, 2.2).fin(FIGHTER_GREY)
    parts = [
        Part("fuselage_nose", "ellipsoid", (2.6, 0.0, 0.0), (5.2, 1.2, 1.3), FIGHTER_GREY),
        Part(
            "fuselage_mid", "cylinder_x", (7.9, 0.0, 0.0), (8.6, 1.5, 1.5), FIGHTER_GREY, taper=0.75
        ),
        Part("nozzle", "cylinder_x", (13.7, 0.0, 0.0), (2.6, 1.1, 1.1), INTAKE_DARK, taper=0.8),
        Part("canopy", "ellipsoid", (3.9, 0.0, 0.7), (2.8, 0.8, 0.75), CANOPY_TINT),
        Part("intake", "box", (5.8, 0.0, -0.85), (2.6, 1.0, 0.5), FIGHTER_GREY),
        *wing,
        *tail,
        fin,
    ]
    points = {
        "nose": (0.0, 0.0, 0.0),
        "tail": (15.0, 0.0, 0.0),
        "fuselage_centre": (7.5, 0.0, 0.0),
        "fin_top": fin_top,
        **wing_points,
    }
    return _centred("fighter", parts, points)


def _transport() -> Family:
    wing_surface = Surface(7.5, 1.4, 1.55, 3.0, 11.1, 0.32, 0.55, 0.3)
    wing, wing_points = wing_surface.wing("wing", TRANSPORT_GREY)
    tail, _ = Surface(18.0, 1.0, 1.0, 2.4, 4.2, 0.16, 0.5, 0.8).wing("tailplane", TRANSPORT_GREY)
    fin, fin_top = Surface(16.6, 1.1, 0.0, 4.0, 4.2, 0.48, 0.55, 1.8).fin(TRANSPORT_GREY)
    nacelle_y, nacelle_z = 4.3, 1.05
    parts = [
        Part("fuselage_nose", "ellipsoid", (2.5, 0.0, 0.0), (5.0, 2.8, 2.9), TRANSPORT_GREY),
        Part("fuselage_mid", "cylinder_x", (9.5, 0.0, 0.0), (9.0, 2.8, 2.9), TRANSPORT_GREY),
        Part(
            "fuselage_tail",
            "cylinder_x",
            (17.0, 0.0, 0.55),
            (6.0, 2.6, 2.2),
            TRANSPORT_GREY,
            taper=0.35,
        ),
        Part("cockpit", "ellipsoid", (2.3, 0.0, 0.85), (1.8, 2.1, 0.7), CANOPY_TINT),
        Part("wing_centre", "box", (9.0, 0.0, wing_surface.at), (3.0, 2.8, 0.36), TRANSPORT_GREY),
        *wing,
        *tail,
        fin,
    ]
    engine = Part("nacelle", "cylinder_x", (7.9, nacelle_y, nacelle_z), (4.2, 1.2, 1.3),
                  TRANSPORT_GREY, taper=0.7)  # fmt: skip
    spinner = Part("spinner", "ellipsoid", (5.6, nacelle_y, nacelle_z), (0.8, 0.6, 0.6), LIGHT_GREY)
    sponson = Part("sponson", "ellipsoid", (9.5, 1.6, -1.1), (4.5, 0.9, 1.0), HULL_GREY)
    parts += _both_sides([engine, spinner, sponson])
    points = {
        "nose": (0.0, 0.0, 0.0),
        "tail": (19.9, 0.0, 0.55),
        "fuselage_centre": (9.5, 0.0, 0.0),
        "fin_top": fin_top,
        "left_engine": (7.9, nacelle_y, nacelle_z),
        "right_engine": (7.9, -nacelle_y, nacelle_z),
        **wing_points,
    }
    return _centred("transport", parts, points)


FAMILIES: MappingProxyType = MappingProxyType(
    {
        "a10": Family("a10", aircraft.RECEIVER_PARTS, MappingProxyType(aircraft.key_points())),
        "fighter": _fighter(),
        "transport": _transport(),
    }
)


assert tuple(FAMILIES) == FAMILY_NAMES


def family(name: str) -> Family:
    return FAMILIES[name]


def families_of(config) -> tuple[str, ...]:
    """The procedural receiver families a dataset draws from (none for a sphere or a user's
    model)."""
    scene = config.scene
    if scene.subject != "receiver" or scene.receiver.model != PROCEDURAL:
        return ()
    return scene.receiver.families


def family_for_sequence(config, seed: int, sequence_id: int) -> str | None:
    """One family per sequence, drawn uniformly (its own stream: a dataset of one family draws
    nothing, so its positions are those it always had)."""
    families = families_of(config)
    if len(families) <= 1:
        return families[0] if families else None
    pick = seeding.generator(seed, sequence_id, seeding.RECEIVER).random()
    return families[min(int(pick * len(families)), len(families) - 1)]

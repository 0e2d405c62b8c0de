"""The procedural receiver: an A-10-class aircraft as pure data (no bpy).

Body frame (docs/thesis.md world axes with the receiver at rest): +X aft (the nose faces the tanker
at −X), +Y to the left, +Z up. Metres. The receiver's **reference point**, the point its label
position names, is the centre of its axis-aligned bounding box at rest, and it is the origin of
this frame: every part below is already shifted so that the box is centred on (0, 0, 0).

The overall size is the A-10's: length 16.26 m (X), span 17.53 m (Y), height 4.47 m (Z). The
published height is taken on the ground, wheels down; in flight the gear is up, so here the
4.47 m runs from the bottom of the main-gear pods to the tops of the fins.

Each part is one primitive with its own mesh (`Part.mesh()`), so the renderer and the tests see
exactly the same vertices: the renderer builds Blender meshes from them, the tests measure them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from stereo_lightning.rotations import euler_to_matrix

LENGTH_M = 16.26
SPAN_M = 17.53
HEIGHT_M = 4.47

SHAPES = ("ellipsoid", "cylinder_x", "box", "tapered_slab")

# Linear RGB. A-10s fly in two-tone grey; the canopy and the engine intakes read darker.
HULL_GREY = (0.23, 0.25, 0.26)
LIGHT_GREY = (0.32, 0.34, 0.35)
CANOPY_TINT = (0.03, 0.045, 0.06)
INTAKE_DARK = (0.05, 0.05, 0.05)

_SEGMENTS = 16  # around a round part; a multiple of 4 puts vertices on the ±Y and ±Z extremes
_RINGS = 8  # latitude bands of an ellipsoid; even, so one ring lies on the equator


def rotation_matrix(rotation_deg) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll) for (roll, pitch, yaw) in degrees: the contract's
    convention, equal to Blender's rotation_mode 'XYZ' with euler (roll, pitch, yaw)."""
    return euler_to_matrix(rotation_deg)


@dataclass(frozen=True)
class Part:
    """One primitive of the receiver, in the body frame.

    shape:
      ellipsoid     `size` = full extents along local X, Y, Z.
      cylinder_x    axis along local X; `size` = (length, diameter in Y, diameter in Z) at the
                    fore (−X) end; the aft end's diameters are `taper` times those.
      box           `size` = full extents.
      tapered_slab  a flat trapezoid of thickness size[2] in the local XY plane: the root edge
                    (local y = −size[1]/2) spans x in ±size[0]/2; the tip edge (y = +size[1]/2)
                    has chord taper·size[0] and its leading (−X) edge moved aft by `sweep`.
                    Rotate it 90° about X for a vertical tail (the tip then points up, +Z).
    `centre` is where the local origin lands; the local frame is rotated by `rotation_deg`
    (roll, pitch, yaw; the contract's XYZ convention) about it.
    """

    name: str
    shape: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float]
    colour: tuple[float, float, float]
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    taper: float = 1.0
    sweep: float = 0.0

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(
                f"part {self.name!r}: unknown shape {self.shape!r}; use one of {SHAPES}"
            )
        if min(self.size) <= 0 or self.taper <= 0:
            raise ValueError(f"part {self.name!r}: sizes and taper must be positive")

    def mesh(self) -> tuple[np.ndarray, tuple[tuple[int, ...], ...]]:
        """(vertices (N, 3) in the body frame, faces as vertex-index tuples, outward winding)."""
        local, faces = _LOCAL_MESHES[self.shape](self)
        world = local @ rotation_matrix(self.rotation_deg).T + np.asarray(self.centre)
        return world, faces

    def smooth_faces(self) -> tuple[bool, ...]:
        """Per face of `mesh()`: shade smooth (the curved sides of round parts) or flat."""
        faces = self.mesh()[1]
        if self.shape == "ellipsoid":
            return (True,) * len(faces)
        if self.shape == "cylinder_x":
            return (True,) * _SEGMENTS + (False, False)
        return (False,) * len(faces)

    def shifted(self, offset) -> Part:
        return replace(self, centre=tuple(float(c) for c in np.asarray(self.centre) + offset))


def _ellipsoid(part: Part):
    a, b, c = (s / 2 for s in part.size)
    vertices = [(0.0, 0.0, c)]
    for ring in range(1, _RINGS):
        polar = np.pi * ring / _RINGS
        for seg in range(_SEGMENTS):
            azimuth = 2 * np.pi * seg / _SEGMENTS
            vertices.append(
                (
                    a * np.sin(polar) * np.cos(azimuth),
                    b * np.sin(polar) * np.sin(azimuth),
                    c * np.cos(polar),
                )
            )
    vertices.append((0.0, 0.0, -c))
    bottom = len(vertices) - 1

    def ring_vertex(ring, seg):
        return 1 + (ring - 1) * _SEGMENTS + seg % _SEGMENTS

    faces = [(0, ring_vertex(1, s), ring_vertex(1, s + 1)) for s in range(_SEGMENTS)]
    for ring in range(1, _RINGS - 1):
        for s in range(_SEGMENTS):
            faces.append(
                (
                    ring_vertex(ring, s),
                    ring_vertex(ring + 1, s),
                    ring_vertex(ring + 1, s + 1),
                    ring_vertex(ring, s + 1),
                )
            )
    faces += [
        (bottom, ring_vertex(_RINGS - 1, s + 1), ring_vertex(_RINGS - 1, s))
        for s in range(_SEGMENTS)
    ]
    return np.array(vertices), tuple(faces)


def _cylinder_x(part: Part):
    length, dy, dz = part.size
    n = _SEGMENTS
    ring = []
    for x, scale in ((-length / 2, 1.0), (length / 2, part.taper)):
        for seg in range(n):
            azimuth = 2 * np.pi * seg / n
            ring.append((x, scale * dy / 2 * np.cos(azimuth), scale * dz / 2 * np.sin(azimuth)))
    # The caps get their own copies of the rim vertices, so smooth shading of the side does
    # not bend the caps' normals (Blender 4.1+ has no auto-smooth to do that for us).
    vertices = np.array(ring + ring)
    faces = [(s, (s + 1) % n, n + (s + 1) % n, n + s) for s in range(n)]
    faces.append(tuple(2 * n + s for s in reversed(range(n))))  # fore cap faces −X
    faces.append(tuple(3 * n + s for s in range(n)))  # aft cap faces +X
    return vertices, tuple(faces)


def _box_faces():
    # Vertex i has x = bit 0, y = bit 1, z = bit 2 of i (0: the −half, 1: the +half).
    return (
        (0, 2, 3, 1),
        (4, 5, 7, 6),
        (0, 1, 5, 4),
        (2, 6, 7, 3),
        (0, 4, 6, 2),
        (1, 3, 7, 5),
    )


def _box(part: Part):
    half = np.asarray(part.size) / 2
    corners = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=float)
    return (corners * 2 - 1) * half, _box_faces()


def _tapered_slab(part: Part):
    chord, span, thickness = part.size
    root_le, root_te = -chord / 2, chord / 2
    tip_le = root_le + part.sweep
    tip_te = tip_le + part.taper * chord
    vertices = []
    for i in range(8):
        at_te, at_tip, on_top = (i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1
        if at_tip:
            x = tip_te if at_te else tip_le
        else:
            x = root_te if at_te else root_le
        vertices.append(
            (x, span / 2 if at_tip else -span / 2, thickness / 2 * (1 if on_top else -1))
        )
    return np.array(vertices), _box_faces()


_LOCAL_MESHES = {
    "ellipsoid": _ellipsoid,
    "cylinder_x": _cylinder_x,
    "box": _box,
    "tapered_slab": _tapered_slab,
}


# Design frame: nose at x = 0, x aft, fuselage centreline at y = z = 0. Shifted to the
# bounding-box centre below. Stations follow A-10 drawings to a few tens of centimetres.
_WING_Z = -0.55  # low wing
_WING_ROOT_LE, _WING_ROOT_CHORD, _WING_TAPER, _WING_SWEEP = 6.2, 3.05, 0.62, 0.45
_ENGINE_X, _ENGINE_Y, _ENGINE_Z, _ENGINE_LEN, _ENGINE_D = 11.3, 1.45, 1.45, 3.9, 1.27
_STAB_X, _STAB_Z, _STAB_SPAN, _STAB_CHORD = 15.16, 0.75, 5.7, 2.2
_FIN_ROOT_Z, _FIN_HEIGHT, _FIN_ROOT_CHORD, _FIN_TAPER, _FIN_SWEEP = 0.15, 2.85, 2.3, 0.6, 0.8
_POD_Z, _POD_HEIGHT = -0.93, 1.08  # main-gear pods under the wing roots, the lowest parts
_WING_HALF_SPAN = SPAN_M / 2 - 0.9  # outboard of the 1.8 m-wide centre section in the fuselage


def _design_parts() -> tuple[Part, ...]:
    wing_x = _WING_ROOT_LE + _WING_ROOT_CHORD / 2
    parts = [
        Part("fuselage_nose", "ellipsoid", (3.4, 0.0, 0.0), (6.8, 1.75, 2.0), HULL_GREY),
        Part("fuselage_mid", "cylinder_x", (6.9, 0.0, 0.0), (7.0, 1.75, 2.0), HULL_GREY, taper=0.8),
        Part(
            "fuselage_tail", "cylinder_x", (13.1, 0.0, 0.15), (5.4, 1.4, 1.6), HULL_GREY, taper=0.3
        ),
        Part("canopy", "ellipsoid", (2.9, 0.0, 0.95), (2.4, 0.95, 0.9), CANOPY_TINT),
        Part(
            "wing_centre",
            "box",
            (wing_x, 0.0, _WING_Z),
            (_WING_ROOT_CHORD, 1.8, 0.42),
            LIGHT_GREY,
        ),
    ]
    # The right half is the left one turned 180° about X: its root (local −y) lands at +y.
    for side, sign, rotation in (
        ("left", 1.0, (0.0, 0.0, 0.0)),
        ("right", -1.0, (180.0, 0.0, 0.0)),
    ):
        parts += _side_parts(side, sign, rotation)
    parts.append(
        Part(
            "horizontal_tail",
            "box",
            (_STAB_X, 0.0, _STAB_Z),
            (_STAB_CHORD, _STAB_SPAN, 0.2),
            LIGHT_GREY,
        )
    )
    return tuple(parts)


def _side_parts(side: str, sign: float, rotation: tuple[float, float, float]) -> list[Part]:
    """One side's wing half, gear pod, engine, intake, pylon and fin (``sign`` +1 left)."""
    fin_x = LENGTH_M - _FIN_ROOT_CHORD / 2  # fin root trailing edges are the aftmost points
    fin_centre_z = _FIN_ROOT_Z + _FIN_HEIGHT / 2
    half_wing_centre_y = 0.9 + _WING_HALF_SPAN / 2
    wing_x = _WING_ROOT_LE + _WING_ROOT_CHORD / 2
    parts = [
        Part(
            f"wing_{side}",
            "tapered_slab",
            (wing_x, sign * half_wing_centre_y, _WING_Z),
            (_WING_ROOT_CHORD, _WING_HALF_SPAN, 0.32),
            LIGHT_GREY,
            rotation_deg=rotation,
            taper=_WING_TAPER,
            sweep=_WING_SWEEP,
        ),
        Part(
            f"gear_pod_{side}",
            "ellipsoid",
            (6.9, sign * 1.9, _POD_Z),
            (3.0, 0.75, _POD_HEIGHT),
            HULL_GREY,
        ),
        Part(
            f"engine_{side}",
            "cylinder_x",
            (_ENGINE_X, sign * _ENGINE_Y, _ENGINE_Z),
            (_ENGINE_LEN, _ENGINE_D, _ENGINE_D),
            LIGHT_GREY,
            taper=0.78,
        ),
        Part(
            f"intake_{side}",
            "cylinder_x",
            (_ENGINE_X - _ENGINE_LEN / 2 - 0.01, sign * _ENGINE_Y, _ENGINE_Z),
            (0.04, _ENGINE_D * 0.8, _ENGINE_D * 0.8),
            INTAKE_DARK,
        ),
        Part(
            f"pylon_{side}",
            "box",
            (_ENGINE_X + 0.2, sign * 1.0, 0.95),
            (2.2, 0.25, 0.7),
            HULL_GREY,
            rotation_deg=(sign * 30.0, 0.0, 0.0),
        ),
        Part(
            f"fin_{side}",
            "tapered_slab",
            (fin_x, sign * _STAB_SPAN / 2, fin_centre_z),
            (_FIN_ROOT_CHORD, _FIN_HEIGHT, 0.16),
            HULL_GREY,
            rotation_deg=(90.0, 0.0, 0.0),  # local +y (the tip) -> +z
            taper=_FIN_TAPER,
            sweep=_FIN_SWEEP,
        ),
    ]
    return parts


def _design_key_points() -> dict[str, tuple[float, float, float]]:
    wing_x = _WING_ROOT_LE + _WING_ROOT_CHORD / 2
    mid_wing_y = 0.9 + _WING_HALF_SPAN / 2
    # Mid-span chord midpoint of a wing half: the LE moves aft by sweep/2, the chord shrinks.
    mid_chord = _WING_ROOT_CHORD * (1 + _WING_TAPER) / 2
    mid_wing_x = _WING_ROOT_LE + _WING_SWEEP / 2 + mid_chord / 2
    tip_chord = _WING_ROOT_CHORD * _WING_TAPER
    tip_x = _WING_ROOT_LE + _WING_SWEEP + tip_chord / 2
    fin_root_le = LENGTH_M - _FIN_ROOT_CHORD
    fin_top_x = fin_root_le + _FIN_SWEEP + _FIN_ROOT_CHORD * _FIN_TAPER / 2
    fin_top_z = _FIN_ROOT_Z + _FIN_HEIGHT
    points = {
        "nose": (0.0, 0.0, 0.0),
        "tail": (15.8, 0.0, 0.15),  # end of the tail cone, between the fins
        "fuselage_centre": (wing_x, 0.0, 0.0),
        "left_wingtip": (tip_x, SPAN_M / 2, _WING_Z),
        "right_wingtip": (tip_x, -SPAN_M / 2, _WING_Z),
        "left_mid_wing": (mid_wing_x, mid_wing_y, _WING_Z),
        "right_mid_wing": (mid_wing_x, -mid_wing_y, _WING_Z),
        "left_fin_top": (fin_top_x, _STAB_SPAN / 2, fin_top_z),
        "right_fin_top": (fin_top_x, -_STAB_SPAN / 2, fin_top_z),
        "left_engine": (_ENGINE_X, _ENGINE_Y, _ENGINE_Z),
        "right_engine": (_ENGINE_X, -_ENGINE_Y, _ENGINE_Z),
    }
    return points


def _bounds(parts) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.concatenate([part.mesh()[0] for part in parts])
    return vertices.min(axis=0), vertices.max(axis=0)


_DESIGN_PARTS = _design_parts()
_lo, _hi = _bounds(_DESIGN_PARTS)
_DESIGN_REFERENCE = (_lo + _hi) / 2

#: The receiver's parts in the body frame, bounding box centred on the origin.
RECEIVER_PARTS: tuple[Part, ...] = tuple(p.shifted(-_DESIGN_REFERENCE) for p in _DESIGN_PARTS)

_KEY_POINTS = MappingProxyType(
    {
        name: np.asarray(point, dtype=float) - _DESIGN_REFERENCE
        for name, point in _design_key_points().items()
    }
)


def bounding_box() -> tuple[np.ndarray, np.ndarray]:
    """(min corner, max corner) of all receiver vertices in the body frame."""
    return _bounds(RECEIVER_PARTS)


def key_points() -> dict[str, np.ndarray]:
    """Named body-frame points (metres; the reference point is the origin), for visibility
    checks: nose, tail, fuselage_centre, left/right_wingtip, left/right_mid_wing,
    left/right_fin_top, left/right_engine."""
    return {name: point.copy() for name, point in _KEY_POINTS.items()}

"""The key points a stereo key-point model detects on each receiver family (numpy only).

The sampler's key points (receivers.py) decide which placements are visible and must not
change, or every dataset's plan would. The detector needs more of them, spread over the whole
airframe so that a rigid fit pins the attitude: the sampler's points plus the tips of the
horizontal tail (and, where the sampler has none, the engines or nozzle), taken from the
family's own meshes. Every point is in the body frame, the label's reference point at the
origin, so a fit of the template to triangulated points gives the label position directly.
"""

from __future__ import annotations

import functools
from types import MappingProxyType

import numpy as np

from stereo_lightning.studio.receivers import family as receiver_family

MIN_LANDMARKS = 10


def _tips(part_vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The outermost points of a surface along ±Y: the mean of the vertices within 5 cm of
    each extreme (a tip edge, not one arbitrary corner of it)."""
    y = part_vertices[:, 1]
    left = part_vertices[y >= y.max() - 0.05].mean(axis=0)
    right = part_vertices[y <= y.min() + 0.05].mean(axis=0)
    return left, right


def _part_vertices(parts, *names: str) -> np.ndarray:
    chosen = [part.mesh()[0] for part in parts if part.name in names]
    if not chosen:
        raise KeyError(f"no part named {' or '.join(names)}")
    return np.concatenate(chosen)


def _centre(parts, name: str) -> np.ndarray:
    vertices = _part_vertices(parts, name)
    return (vertices.min(axis=0) + vertices.max(axis=0)) / 2


@functools.cache
def landmarks(family_name: str) -> MappingProxyType:
    """name → (3,) body-frame point, at least MIN_LANDMARKS of them, in a fixed order."""
    fam = receiver_family(family_name)
    points = {name: np.asarray(p, dtype=float) for name, p in fam.key_points.items()}
    tail_parts = {
        "a10": ("horizontal_tail",),
        "fighter": ("stabiliser_left", "stabiliser_right"),
        "transport": ("tailplane_left", "tailplane_right"),
    }[family_name]
    left_tip, right_tip = _tips(_part_vertices(fam.parts, *tail_parts))
    points["left_tailplane_tip"], points["right_tailplane_tip"] = left_tip, right_tip
    if family_name == "fighter":  # single engine: its nozzle and its intake stand in
        points["nozzle"] = _centre(fam.parts, "nozzle")
        points["intake"] = _centre(fam.parts, "intake")
    if len(points) < MIN_LANDMARKS:
        raise ValueError(f"{family_name}: {len(points)} landmarks, fewer than {MIN_LANDMARKS}")
    return MappingProxyType(points)


def template(family_name: str) -> tuple[tuple[str, ...], np.ndarray]:
    """(names, (K, 3) points) of a family's landmarks, in their fixed order."""
    named = landmarks(family_name)
    return tuple(named), np.stack(list(named.values()))

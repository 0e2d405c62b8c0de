"""The static boom, as the pixels it covers: the classical pipeline drops them.

The boom is fixed to the tanker, so its image is the same in every frame; the industry
pipeline removes the points it produces with a filter built from its known geometry (thesis
2.1, "a distance filter, then a shelled model"). Here the boom's meshes (the scene's own pure
data, ``boom_parts()``) are projected into each camera and filled; the mask is dilated by the
matching block's half-width, because SGBM smears a near object's disparity that far.
"""

from __future__ import annotations

import cv2
import numpy as np

from stereo_lightning.studio.boom import boom_parts
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.model_cloud import triangles_of

_SUBPIXEL_BITS = 4


def boom_mask(rig: StereoRig, side: str, parts=None, dilate_px: int = 3) -> np.ndarray:
    """Boolean H×W mask of the pixels the boom covers in one camera's image."""
    parts = boom_parts() if parts is None else parts
    mask = np.zeros((rig.height, rig.width), dtype=np.uint8)
    for part in parts:
        triangles = triangles_of(*part.mesh())
        pixels, depth = rig.project(triangles.reshape(-1, 3), side)
        pixels, depth = pixels.reshape(-1, 3, 2), depth.reshape(-1, 3)
        # The boom starts beside the cameras; a triangle reaching behind the image plane would
        # project wrongly, and none of its area is in view there anyway.
        for corners in pixels[np.all(depth > 0.05, axis=1)]:
            points = np.round(corners * (1 << _SUBPIXEL_BITS)).astype(np.int64)
            if np.abs(points).max() > 2**30:
                continue
            cv2.fillConvexPoly(mask, points.astype(np.int32), 1, cv2.LINE_8, _SUBPIXEL_BITS)
    if dilate_px > 0:
        kernel = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), dtype=np.uint8)
        mask = cv2.dilate(mask, kernel)
    return mask.astype(bool)


def matches_in_mask(
    disparity: np.ndarray, right_mask: np.ndarray, origin: tuple[int, int] = (0, 0)
) -> np.ndarray:
    """Left pixels whose match (column − disparity) falls on the right image's mask: in the
    right view the boom hides their partner, so their disparity is the boom's or nonsense.
    ``origin`` (row, column): where ``disparity`` starts in the image (``right_mask`` is the
    whole image's); the answer has the disparity's shape."""
    # Only the matched pixels: a search window leaves most of the map unmatched, and the
    # whole 640 × 360 grid cost 6–19 ms a pair.
    r0, c0 = origin
    rows, cols = np.nonzero(np.isfinite(disparity))
    partner = np.round(cols + c0 - disparity[rows, cols].astype(np.float64)).astype(np.int64)
    inside = (partner >= 0) & (partner < right_mask.shape[1])
    rows, cols, partner = rows[inside], cols[inside], partner[inside]
    hit = np.zeros(disparity.shape, dtype=bool)
    hit[rows, cols] = right_mask[rows + r0, partner]
    return hit

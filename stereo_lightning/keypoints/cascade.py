"""Where the second look of a detector-then-landmarks cascade falls (numpy only).

The key-point network sees a pair at its input size (320 × 180): a receiver at 50 m covers
about 80 px of it, a third of what it covers at 17 m. With the rig's full-resolution images at
hand (640 × 360), a first pass places the receiver; a second pass crops the window around it
from both full images, the same pixels of each so that the pair stays rectified, and runs the
same network there, so that a far receiver fills the input as a near one does. The window is
``zoom`` times smaller than the image: a receiver at range r appears in it as one at
r / zoom appears in the whole image.
"""

from __future__ import annotations

import numpy as np

from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig

# A receiver beyond this is looked at again, brought as close as it (docs/keypoints.md).
CASCADE_FROM_M = 25.0


def zoom_for(range_m: float, from_m: float, max_zoom: float) -> float:
    """How much closer the second look brings a receiver the first pass placed at ``range_m``:
    as if at ``from_m`` (no closer than it is, 1: no second look), at most ``max_zoom``."""
    if not (from_m > 0 and max_zoom >= 1):
        raise ValueError(f"from_m must be positive and max_zoom at least 1: {from_m}, {max_zoom}")
    if not np.isfinite(range_m) or range_m <= from_m:
        return 1.0
    return float(min(range_m / from_m, max_zoom))


def window_of(
    rig: StereoRig, position, zoom: float, aspect_of: tuple[int, int]
) -> tuple[tuple[int, int], tuple[int, int]]:
    """((column, row) origin, (width, height)) of the window ``zoom`` times smaller than the
    rig's images, of the network input's aspect ``aspect_of`` (width, height), centred between
    where the receiver's reference point ``position`` falls in the two views and moved
    inside the images: the same window serves both."""
    width = min(rig.width, round(rig.width / zoom))
    height = min(rig.height, round(width * aspect_of[1] / aspect_of[0]))
    seen = [rig.project(np.asarray(position, float), side)[0] for side in (LEFT, RIGHT)]
    centre = np.mean(seen, axis=0)
    if not np.isfinite(centre).all():  # a first pass that placed it nowhere: the middle
        centre = np.array([rig.width / 2, rig.height / 2])
    c0 = int(np.clip(np.round(centre[0] - width / 2), 0, rig.width - width))
    r0 = int(np.clip(np.round(centre[1] - height / 2), 0, rig.height - height))
    return (c0, r0), (width, height)

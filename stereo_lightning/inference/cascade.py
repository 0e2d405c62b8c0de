"""The key-point network twice: the whole pair, then the window around the receiver it found.

``CascadeKeypointPredictor(first)`` answers as ``first`` (an ``inference.pair.
KeypointPairPredictor``) does, one call a pair. Where the first pass places the receiver
beyond ``from_m``, the same network looks again at the window of both full-resolution images
around it (``keypoints.cascade``), scaled to its input, and the landmarks found there are
triangulated through that window's rig (``StereoRig.window``). The second answer is kept
unless it flags itself where the first did not (a window that cut the receiver); ``stage``
says which answered.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from stereo_lightning.inference.pair import first_pose
from stereo_lightning.keypoints.cascade import CASCADE_FROM_M, window_of, zoom_for
from stereo_lightning.keypoints.estimator import KeypointGeometry
from stereo_lightning.models.keypoint import STRIDE
from stereo_lightning.models.preprocessing import resize_area, to_chw_float

# The window is at most this many times smaller than the image: 2 puts the 320 × 180 input on
# a 640 × 360 image's own pixels, so that the second look never upsamples.
MAX_ZOOM = 2.0


class CascadeKeypointPredictor:
    """``predictor(left, right)``: ``first``'s answer (its dict, with ``stage``), or the second
    look's where the first placed the receiver beyond ``from_m`` metres."""

    def __init__(self, first, from_m: float = CASCADE_FROM_M, max_zoom: float = MAX_ZOOM):
        self.first, self.from_m, self.max_zoom = first, from_m, max_zoom
        self.geometry = first.geometry  # the whole image's: what a caller's finish reads
        self._window_geometry = {}  # by window size: the input → window pixel scale

    def __call__(self, left: np.ndarray, right: np.ndarray) -> dict:
        began = time.perf_counter()
        found = self.first(left, right)
        zoom = zoom_for(float(found["position"][0]), self.from_m, self.max_zoom)
        if zoom <= 1.0:
            return {**found, "stage": "whole"}
        rig = self.geometry.rig
        (c0, r0), (width, height) = window_of(rig, found["position"], zoom, self.first.size)
        window_rig = rig.window((c0, r0), (width, height))
        crops = [image[r0 : r0 + height, c0 : c0 + width] for image in (left, right)]
        second = self._second_look(crops, window_rig)
        timings = {**found["timings_ms"], "cascade_ms": 1e3 * (time.perf_counter() - began)}
        if second["low_confidence"] and not found["low_confidence"]:
            return {**found, "stage": "whole", "timings_ms": timings}
        return {**second, "stage": "window", "zoom": zoom, "timings_ms": timings}

    def _second_look(self, crops, window_rig) -> dict:
        whole = self.geometry
        size = (window_rig.width, window_rig.height)
        if size not in self._window_geometry:
            self._window_geometry[size] = KeypointGeometry(
                window_rig, list(whole.bodies), self.first.size, STRIDE,
                min_confidence=whole.min_confidence, max_attitude_deg=whole.max_attitude_deg,
                consensus_sigmas=whole.consensus_sigmas,
            )  # fmt: skip
        geometry = self._window_geometry[size]
        width, height = self.first.size
        images = np.stack([to_chw_float(resize_area(c, height, width)) for c in crops])
        heat, offsets = self.first.run_network(images)
        return first_pose(
            geometry.poses(torch.as_tensor(heat), torch.as_tensor(offsets), rigs=[window_rig])
        )

"""Semi-global block matching on the rectified pair, and the sensed point cloud it gives.

The rig needs no rectification: parallel cameras with identical intrinsics put every scene point
on the same image row in both views, so OpenCV's StereoSGBM runs on the rendered images as they
are, and depth is f·B/d directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stereo_lightning.studio.camera import LEFT, StereoRig

# SGBM's output is fixed-point with 4 fractional bits.
_DISPARITY_SCALE = 16.0


@dataclass(frozen=True)
class SGBMParams:
    """StereoSGBM's knobs. P1/P2 follow OpenCV's recommendation (8 and 32 × channels ×
    block²). The block is 3 px: at 320×180 a 5-px block smears the receiver's disparity
    over the ground beside its edges and across its own depth steps; 3 px cut the sensed
    cloud's median distance to the true surface from 16.8 to 14.8 cm and the RMSE of the
    whole baseline on 40 pairs of cnn-12-20-bg-rot-small from 29.7 to 20.4 cm (7 px: worse)."""

    num_disparities: int = 96  # a multiple of 16, covering the nearest point's disparity
    block_size: int = 3
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    mode: int = cv2.STEREO_SGBM_MODE_SGBM_3WAY

    def __post_init__(self):
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(
                f"num_disparities must be a positive multiple of 16, not {self.num_disparities}"
            )
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and positive, not {self.block_size}")

    def matcher(self, channels: int) -> cv2.StereoSGBM:
        area = channels * self.block_size**2
        return cv2.StereoSGBM_create(
            minDisparity=0,
            numDisparities=self.num_disparities,
            blockSize=self.block_size,
            P1=8 * area,
            P2=32 * area,
            disp12MaxDiff=self.disp12_max_diff,
            uniquenessRatio=self.uniqueness_ratio,
            speckleWindowSize=self.speckle_window_size,
            speckleRange=self.speckle_range,
            mode=self.mode,
        )


def num_disparities_for(rig: StereoRig, nearest_depth_m: float) -> int:
    """The smallest multiple of 16 that covers the disparity of a point at the nearest depth."""
    if nearest_depth_m <= 0:
        raise ValueError(f"nearest depth must be positive, not {nearest_depth_m}")
    return 16 * max(1, math.ceil(float(rig.disparity(nearest_depth_m)) / 16))


def disparity_map(left: np.ndarray, right: np.ndarray, params: SGBMParams) -> np.ndarray:
    """Left-view disparity in pixels (float32, H×W); NaN where SGBM found no match.

    SGBM leaves the leftmost ``num_disparities`` columns unmatched (their match could lie left
    of the right image); that is 30 % of a 320-px image at 96 disparities, and a receiver near
    the left edge would lose a wing. Padding both images on the left by that many columns
    lets those pixels match whenever their partner is inside the right image.
    """
    if left.shape != right.shape:
        raise ValueError(f"left {left.shape} and right {right.shape} images differ in size")
    channels = 1 if left.ndim == 2 else left.shape[2]
    pad = params.num_disparities
    padded = [
        cv2.copyMakeBorder(image, 0, 0, pad, 0, cv2.BORDER_REPLICATE) for image in (left, right)
    ]
    raw = params.matcher(channels).compute(*padded)[:, pad:]
    disparity = raw.astype(np.float32) / _DISPARITY_SCALE
    disparity[raw <= 0] = np.nan  # invalid (minDisparity − 1) and zero (at infinity)
    return disparity


def untextured_mask(image: np.ndarray, block_size: int, min_gradient: float) -> np.ndarray:
    """Pixels whose neighbourhood has too little horizontal intensity change to match.

    Stereo matching along a row is ill-posed where the image does not change along the row:
    the haze line at the horizon, flat sky, the boom's long edges. SGBM's smoothness term
    fills such places with a neighbour's disparity (the receiver's, at the horizon), so they
    are dropped: the mean |∂I/∂u| over the matching block must reach ``min_gradient`` grey
    levels per pixel.
    """
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    gradient = np.abs(cv2.Sobel(grey.astype(np.float32), cv2.CV_32F, 1, 0, ksize=3)) / 4.0
    mean = cv2.blur(gradient, (block_size, block_size))
    return mean < min_gradient


def point_cloud(
    disparity: np.ndarray,
    rig: StereoRig,
    far_m: float,
    exclude: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World points of the left view's valid disparities nearer than ``far_m``.

    ``exclude`` is a boolean H×W mask of left-image pixels to drop (the boom). Returns the
    points (N, 3) and their pixel indices (N, 2: row, column).
    """
    if disparity.shape != (rig.height, rig.width):
        raise ValueError(
            f"disparity map is {disparity.shape[1]}x{disparity.shape[0]}, "
            f"the rig {rig.width}x{rig.height}"
        )
    min_disparity = float(rig.disparity(far_m))
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(disparity) & (disparity > min_disparity)
    if exclude is not None:
        valid &= ~exclude
    rows, cols = np.nonzero(valid)
    # Pixel (row i, column j) has its centre at (j + 0.5, i + 0.5): camera.py's convention.
    pixels = np.stack([cols + 0.5, rows + 0.5], axis=1)
    depth = rig.depth_from_disparity(disparity[rows, cols].astype(float))
    return rig.back_project(pixels, depth, LEFT), np.stack([rows, cols], axis=1)

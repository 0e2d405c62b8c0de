"""Semi-global block matching on the rectified pair, and the sensed point cloud it gives.

The rig needs no rectification: parallel cameras with identical intrinsics put every scene point
on the same image row in both views, so OpenCV's StereoSGBM runs on the rendered images as they
are, and depth is f·B/d directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from stereo_lightning.studio.camera import LEFT, StereoRig

# An image part: (rows, columns), each a half-open pixel range.
Box = tuple[tuple[int, int], tuple[int, int]]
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


@dataclass(frozen=True)
class SearchWindow:
    """Where SGBM looks: rows and columns of the left image (half-open pixel ranges) and the
    disparities searched there, from 0 up. A trusted start says where the receiver is, so the
    rest of the image and the disparities of anything nearer need not be matched. The floor
    stays at 0: searched from the receiver's farthest disparity up, the ground and the sky
    behind it (3–10 px away) took false matches at the receiver's depth, and the 640 × 360
    hybrid's RMSE rose from 5.7 to 33 cm on 60 test pairs."""

    rows: tuple[int, int]
    cols: tuple[int, int]
    num_disparities: int  # a multiple of 16, covering the nearest point's disparity
    # Every row_step-th row only: disparity runs along rows, so skipping rows keeps each
    # match's precision and loses only density (ICP's refinement fits a few hundred of the
    # thousands of points a window senses).
    row_step: int = 1
    grey: bool = False  # match the grey images (OpenCV's weights), not the three channels

    def __post_init__(self):
        (r0, r1), (c0, c1) = self.rows, self.cols
        if not (0 <= r0 < r1 and 0 <= c0 < c1):
            raise ValueError(f"an empty search window: rows {self.rows}, columns {self.cols}")
        if self.row_step < 1:
            raise ValueError(f"row_step must be at least 1, not {self.row_step}")
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(
                f"num_disparities must be a positive multiple of 16, not {self.num_disparities}"
            )

    @property
    def cells(self) -> int:
        """SGBM's work here: the pixels it matches (the crop reaches num_disparities columns
        left of the window, see disparity_map) times the disparities at each."""
        (r0, r1), (c0, c1) = self.rows, self.cols
        rows = len(range(r0, r1, self.row_step))
        return rows * (c1 - c0 + self.num_disparities) * self.num_disparities

    def holds(self, other: SearchWindow) -> bool:
        """Whether SGBM here covered the box and the disparities ``other`` asks for (at this
        window's own row step, which may be the sparser)."""
        (r0, r1), (c0, c1) = self.rows, self.cols
        (q0, q1), (d0, d1) = other.rows, other.cols
        inside = r0 <= q0 and q1 <= r1 and c0 <= d0 and d1 <= c1
        return inside and self.num_disparities >= other.num_disparities

    def within(self, max_cells: int) -> SearchWindow:
        """The same window with every n-th row only, the least n that brings SGBM's work to
        ``max_cells``: a near receiver covers more pixels and more disparities, so its pair
        would take several times a far one's."""
        if max_cells < 1:
            raise ValueError(f"max_cells must be at least 1, not {max_cells}")
        found = replace(
            self, row_step=max(1, math.ceil(replace(self, row_step=1).cells / max_cells))
        )
        while found.cells > max_cells and found.row_step < found.rows[1] - found.rows[0]:
            found = replace(found, row_step=found.row_step + 1)  # an odd count of rows
        return found


def disparity_map(
    left: np.ndarray,
    right: np.ndarray,
    params: SGBMParams,
    window: SearchWindow | None = None,
) -> np.ndarray:
    """Left-view disparity in pixels (float32, H×W); NaN where SGBM found no match, and
    outside ``window`` when one is given (SGBM then runs on that crop, at its disparities,
    rows and channels).

    SGBM leaves the leftmost ``num_disparities`` columns of what it is given
    unmatched (their match could lie left of the right image); that is 30 % of a 320-px image
    at 96 disparities, and a receiver near the left edge would lose a wing. So the crop (the
    whole image without a window) starts that many columns left of the first column wanted,
    padded by replication where that is left of the image, and every wanted pixel can match
    whenever its partner is inside the right image.
    """
    if left.shape != right.shape:
        raise ValueError(f"left {left.shape} and right {right.shape} images differ in size")
    height, width = left.shape[:2]
    step = 1
    if window is not None:
        params = replace(params, num_disparities=window.num_disparities)
        (r0, r1), (c0, c1) = window.rows, window.cols
        r1, c1, step = min(r1, height), min(c1, width), window.row_step
        if window.grey and left.ndim == 3:
            left, right = (cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) for image in (left, right))
    else:
        (r0, r1), (c0, c1) = (0, height), (0, width)
    channels = 1 if left.ndim == 2 else left.shape[2]
    reach = params.num_disparities
    first = c0 - reach
    crops = [image[r0:r1:step, max(first, 0) : c1] for image in (left, right)]
    if first < 0:
        crops = [cv2.copyMakeBorder(c, 0, 0, -first, 0, cv2.BORDER_REPLICATE) for c in crops]
    raw = params.matcher(channels).compute(*crops)[:, reach:]
    found = raw.astype(np.float32) / _DISPARITY_SCALE
    found[raw <= 0] = np.nan  # invalid (minDisparity − 1) and zero (at infinity)
    if window is None:
        return found
    disparity = np.full((height, width), np.nan, dtype=np.float32)
    disparity[r0:r1:step, c0:c1] = found
    return disparity


def window_around(
    rig: StereoRig,
    points_world: np.ndarray,
    margin_m: float,
    block_size: int,
) -> SearchWindow | None:
    """The search window that holds ``points_world`` (the receiver's model at a learned pose)
    in the left image and in depth, were the pose off by up to ``margin_m`` in any direction:
    the nearest depth brought nearer by the margin (the disparities searched reach it) and the
    image box grown by the margin's width at that depth (and half a block). None where no
    point is in front of the camera."""
    if margin_m < 0:
        raise ValueError(f"margin must be at least 0 m, not {margin_m}")
    pixels, depth = rig.project(points_world, LEFT)
    ahead = depth > 0
    if not ahead.any():
        return None
    pixels, depth = pixels[ahead], depth[ahead]
    near = max(float(depth.min()) - margin_m, 0.5)
    grow = rig.focal_px * margin_m / near + block_size // 2 + 1
    c0 = int(np.clip(np.floor(pixels[:, 0].min() - grow), 0, rig.width - 1))
    c1 = int(np.clip(np.ceil(pixels[:, 0].max() + grow), c0 + 1, rig.width))
    r0 = int(np.clip(np.floor(pixels[:, 1].min() - grow), 0, rig.height - 1))
    r1 = int(np.clip(np.ceil(pixels[:, 1].max() + grow), r0 + 1, rig.height))
    nearest = int(np.ceil(rig.disparity(near)))
    return SearchWindow((r0, r1), (c0, c1), 16 * max(1, math.ceil((nearest + 1) / 16)))


def untextured_mask(
    image: np.ndarray, block_size: int, min_gradient: float, box: Box | None = None
) -> np.ndarray:
    """Pixels whose neighbourhood has too little horizontal intensity change to match.

    Stereo matching along a row is ill-posed where the image does not change along the row:
    the haze line at the horizon, flat sky, the boom's long edges. SGBM's smoothness term
    fills such places with a neighbour's disparity (the receiver's, at the horizon), so they
    are dropped: the mean |∂I/∂u| over the matching block must reach ``min_gradient`` grey
    levels per pixel. ``box`` (rows, columns: half-open ranges): the mask of that part of the
    image only, the same values as the whole image's there (it is computed on the box grown
    by the filters' reach).
    """
    (r0, r1), (c0, c1) = box if box is not None else ((0, image.shape[0]), (0, image.shape[1]))
    reach = block_size // 2 + 1  # the blur's half-width, plus the Sobel's one pixel
    top, left = max(r0 - reach, 0), max(c0 - reach, 0)
    crop = image[top : min(r1 + reach, image.shape[0]), left : min(c1 + reach, image.shape[1])]
    grey = crop if crop.ndim == 2 else cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
    gradient = np.abs(cv2.Sobel(grey.astype(np.float32), cv2.CV_32F, 1, 0, ksize=3)) / 4.0
    mean = cv2.blur(gradient, (block_size, block_size))
    return mean[r0 - top : r1 - top, c0 - left : c1 - left] < min_gradient


def point_cloud(
    disparity: np.ndarray,
    rig: StereoRig,
    far_m: float,
    exclude: np.ndarray | None = None,
    origin: tuple[int, int] = (0, 0),
) -> tuple[np.ndarray, np.ndarray]:
    """World points of the left view's valid disparities nearer than ``far_m``.

    ``exclude`` is a boolean mask of left-image pixels to drop (the boom), the disparity's
    shape. ``origin`` (row, column): where ``disparity`` starts in the image, when it is a
    part of it (a search window's box). Returns the points (N, 3) and their pixel indices
    (N, 2: row, column, in the whole image).
    """
    (height, width), (r0, c0) = disparity.shape, origin
    if not (0 <= r0 and r0 + height <= rig.height and 0 <= c0 and c0 + width <= rig.width):
        raise ValueError(
            f"disparity map is {width}x{height} at ({c0}, {r0}), "
            f"not inside the rig's {rig.width}x{rig.height}"
        )
    min_disparity = float(rig.disparity(far_m))
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(disparity) & (disparity > min_disparity)
    if exclude is not None:
        valid &= ~exclude
    rows, cols = np.nonzero(valid)
    found = disparity[rows, cols].astype(float)
    rows, cols = rows + r0, cols + c0
    # Pixel (row i, column j) has its centre at (j + 0.5, i + 0.5): camera.py's convention.
    pixels = np.stack([cols + 0.5, rows + 0.5], axis=1)
    depth = rig.depth_from_disparity(found)
    return rig.back_project(pixels, depth, LEFT), np.stack([rows, cols], axis=1)

"""The one preprocessing every network input goes through, in training and in deployment.

Left and right images (H×W×3 uint8, any size) → |L − R| per channel (uint8, exact) → resized
to the network's input with ``cv2.INTER_AREA`` (pixel-area averaging, i.e. a box filter for
the 2× reduction 640×360 → 320×180) → float32 in [0, 1] → channels first (3, H, W).

The difference is taken before resizing, as the thesis saved difference images and scaled
those. Channel order is passed through untouched: feed the same order (RGB) everywhere.
Pure numpy + OpenCV: no torch here, so data loaders and the live predictor share it.
"""

from __future__ import annotations

import cv2
import numpy as np


def _check_image(image: np.ndarray, which: str) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        kind = getattr(image, "dtype", type(image).__name__)
        raise ValueError(f"{which} image must be a uint8 numpy array, got {kind}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{which} image must be H×W×3, got shape {image.shape}")


def difference_image_uint8(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """|L − R| per channel, H×W×3 uint8, at the images' own size."""
    _check_image(left, "left")
    _check_image(right, "right")
    if left.shape != right.shape:
        raise ValueError(f"left {left.shape} and right {right.shape} images differ in size")
    return cv2.absdiff(left, right)


def resize_area(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """H×W×3 uint8 → height×width×3 uint8 by pixel-area averaging (no-op at the same size)."""
    if image.shape[:2] == (height, width):
        return image
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


def to_chw_float(image: np.ndarray) -> np.ndarray:
    """H×W×3 uint8 → 3×H×W float32 in [0, 1]."""
    return np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32) / np.float32(255.0)


def network_input(left: np.ndarray, right: np.ndarray, height: int, width: int) -> np.ndarray:
    """A stereo pair → the 3×height×width float32 difference image a network takes."""
    return to_chw_float(resize_area(difference_image_uint8(left, right), height, width))

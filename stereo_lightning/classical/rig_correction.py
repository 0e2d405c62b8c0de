"""Telling SGBM + ICP the true rig of a miscalibrated pair (studio/rig_error.py).

A real system knows only its nominal calibration; a simulation knows the truth, and the gap
between the two runs is what the calibration error costs. With the truth the pair is made
rectified again, exactly:

- the right camera's turn is undone by a homography, H = K · R_nominalᵀ · R_true · K⁻¹: a
  rotation about a camera's own centre moves every pixel independently of depth, so the
  warped image is the one a right camera at the nominal orientation would have taken;
- its baseline is then ``baseline_scale`` × the nominal one, which the rig with only that
  part of the error (``scaled_rig``) turns into depth: the left camera, the reference of
  every point, has not moved.
"""

from __future__ import annotations

import cv2
import numpy as np

from stereo_lightning.studio.camera import RIGHT, StereoRig
from stereo_lightning.studio.rig_error import RightCameraError

# camera.py's pixels are continuous (the top-left pixel's centre is (0.5, 0.5)); OpenCV's
# warps put it at (0, 0).
_CV_TO_CONTINUOUS = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])


def orientation_homography(rig: StereoRig, error: RightCameraError) -> np.ndarray:
    """3×3, OpenCV pixel convention: a pixel of the true right camera → the pixel of the
    same ray in a right camera at the nominal orientation."""
    true, nominal = rig.with_error(error), rig.nominal
    continuous = rig.K @ nominal.rotation(RIGHT).T @ true.rotation(RIGHT) @ np.linalg.inv(rig.K)
    return np.linalg.inv(_CV_TO_CONTINUOUS) @ continuous @ _CV_TO_CONTINUOUS


def to_nominal_orientation(
    rig: StereoRig, error: RightCameraError, right_image: np.ndarray
) -> np.ndarray:
    """The right image re-projected to the nominal orientation (bilinear; pixels that come
    from outside the true image are black, which SGBM's texture check leaves out)."""
    if not any((error.roll_deg, error.pitch_deg, error.yaw_deg)):
        return right_image
    return _warped(rig, right_image, orientation_homography(rig, error))


def from_nominal_orientation(
    rig: StereoRig, error: RightCameraError, right_image: np.ndarray
) -> np.ndarray:
    """The inverse warp: a nominal right image re-projected to the turned camera's orientation.
    Followed by ``to_nominal_orientation`` it gives the image back on its own pixel grid, blurred
    by two interpolations: what the interpolation alone costs (``rectification_cost``)."""
    if not any((error.roll_deg, error.pitch_deg, error.yaw_deg)):
        return right_image
    return _warped(rig, right_image, np.linalg.inv(orientation_homography(rig, error)))


def _warped(rig: StereoRig, image: np.ndarray, homography: np.ndarray) -> np.ndarray:
    return cv2.warpPerspective(
        image, homography, (rig.width, rig.height), flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0,
    )  # fmt: skip


def scaled_rig(rig: StereoRig, error: RightCameraError) -> StereoRig:
    """The rectified rig after ``to_nominal_orientation``: nominal but for the baseline."""
    return rig.with_error(RightCameraError(baseline_scale=error.baseline_scale))

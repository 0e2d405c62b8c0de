"""The classical baseline end to end: SGBM → receiver point cloud → ICP → reference point.

One ``ClassicalEstimator`` per dataset (rig, model cloud, boom mask and parameters fixed);
``estimate(left, right)`` returns the position of the receiver's reference point and the time
each stage took.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from stereo_lightning.classical.boom import boom_mask, matches_in_mask
from stereo_lightning.classical.icp import (
    ICPParams,
    ICPResult,
    centroid_guess,
    downsample,
    icp,
    translation_search,
)
from stereo_lightning.classical.rig_correction import scaled_rig, to_nominal_orientation
from stereo_lightning.classical.stereo import (
    SGBMParams,
    disparity_map,
    point_cloud,
    untextured_mask,
)
from stereo_lightning.studio.camera import LEFT, SIDES, StereoRig
from stereo_lightning.studio.model_cloud import ModelCloud
from stereo_lightning.studio.rig_error import RightCameraError

STAGES = ("sgbm_ms", "cloud_ms", "icp_ms", "total_ms")


@dataclass(frozen=True)
class CloudParams:
    """How the receiver's region is cut out of the disparity map."""

    far_m: float = 40.0  # drop farther points: the ground (hundreds of metres down) and sky
    # Subsample the sensed cloud to this many points (ICP cost): 2000 against 1000 was
    # measured at 14.0 against 15.3 cm RMSE on 40 pairs, ICP 148 against 125 ms CPU.
    max_points: int = 2000
    outlier_neighbours: int = 8  # statistical outlier removal: k nearest neighbours…
    outlier_sigmas: float = 2.5  # …drop points whose mean distance is this many σ above the mean
    max_radius_m: float = 13.0  # and points farther than this from the cloud's median
    min_points: int = 50  # fewer than this and there is no receiver to fit
    confident_points: int = 300  # fewer than this (the boom hides most of it): low confidence
    min_gradient: float = 2.0  # grey levels per pixel along the row (see untextured_mask)
    seed: int = 0


class NoReceiverError(RuntimeError):
    """Too few sensed points in the receiver's region to run ICP; ``timings_ms`` holds what
    the stages before the refusal took."""

    timings_ms: dict[str, float] | None = None


def remove_outliers(points: np.ndarray, params: CloudParams) -> np.ndarray:
    """Keep points near the cloud's median and not isolated from their neighbours.

    Stereo mismatches scatter along the line of sight, far from the surfaces; the receiver is
    at most about 12.2 m (its half-diagonal) from its reference point, so a radius around the
    median (robust to the scatter) trims gross ones, and the neighbour statistic the rest.
    """
    if len(points) <= params.outlier_neighbours:
        return points
    median = np.median(points, axis=0)
    points = points[np.linalg.norm(points - median, axis=1) <= params.max_radius_m]
    if len(points) <= params.outlier_neighbours:
        return points
    distance, _ = cKDTree(points).query(points, k=params.outlier_neighbours + 1, workers=1)
    mean_distance = distance[:, 1:].mean(axis=1)
    limit = mean_distance.mean() + params.outlier_sigmas * mean_distance.std()
    return points[mean_distance <= limit]


@dataclass
class Estimate:
    position: np.ndarray  # (3,) world position of the reference point, metres
    rotation: np.ndarray  # (3, 3) body → world
    sensed_points: int  # after cutting and outlier removal
    icp: ICPResult
    timings_ms: dict[str, float] = field(default_factory=dict)
    rotation_deg: float = 0.0  # the fit's turn from the nominal attitude (before any fallback)
    # Few sensed points, or a free fit turned beyond the dataset's rotation noise (then the
    # position is the fixed-attitude fit's): the prediction is kept, flagged.
    low_confidence: bool = False
    # Which start ICP's kept fit came from: its own translation search, or a learned
    # estimate handed in (``estimate(start=…)``), whichever ended with the smaller residual.
    started_from: str = "search"


class ClassicalEstimator:
    model_voxel_m = 0.2

    def __init__(
        self,
        rig: StereoRig,
        model: ModelCloud,
        sgbm: SGBMParams | None = None,
        cloud: CloudParams | None = None,
        icp_params: ICPParams | None = None,
        boom_dilate_px: int | None = None,
        max_rotation_deg: float = 15.0,
    ):
        """``boom_dilate_px``: leave out the pixels the static boom covers, grown by this many
        (None: keep them; ``boom.boom_mask``); ``max_rotation_deg``: the largest plausible
        turn from the nominal attitude (from the dataset's rotation noise); a fit turned
        farther is replaced by a fixed-attitude fit, and 0 fixes the attitude from the start
        (a dataset without rotation noise)."""
        self.rig = rig
        # ICP's cost follows the model's size: one point per 20-cm voxel (8.6k of the 30k) was
        # measured as accurate (19.6 against 20.4 cm at 10 cm) and 12 % faster.
        self.model = downsample(model, self.model_voxel_m)
        self.sgbm = sgbm or SGBMParams()
        self.cloud = cloud or CloudParams()
        self.icp_params = icp_params or ICPParams()
        self.boom_dilate_px = boom_dilate_px
        self._boom_masks: dict[StereoRig, tuple[np.ndarray, np.ndarray]] = {}
        self.max_rotation_deg = float(max_rotation_deg)
        self.viewpoint = rig.centre(LEFT)  # the sensed cloud is the left camera's view

    def boom_masks(self, rig: StereoRig | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The (left, right) pixels the boom covers in ``rig`` (default: the estimator's)."""
        rig = rig or self.rig
        if self.boom_dilate_px is None:
            return None
        if rig in self._boom_masks:
            return self._boom_masks[rig]
        masks = tuple(boom_mask(rig, side, dilate_px=self.boom_dilate_px) for side in SIDES)
        if rig == self.rig:  # a drifted rig differs per sequence: kept only for the pair
            self._boom_masks[rig] = masks
        return masks

    def sensed_cloud(
        self, disparity: np.ndarray, left: np.ndarray, rig: StereoRig | None = None
    ) -> np.ndarray:
        rig = rig or self.rig
        exclude = untextured_mask(left, self.sgbm.block_size, self.cloud.min_gradient)
        masks = self.boom_masks(rig)
        if masks is not None:
            left_boom, right_boom = masks
            exclude |= left_boom | matches_in_mask(disparity, right_boom)
        points, _ = point_cloud(disparity, rig, self.cloud.far_m, exclude)
        if len(points) > self.cloud.max_points:
            rng = np.random.default_rng(self.cloud.seed)
            points = points[rng.choice(len(points), self.cloud.max_points, replace=False)]
        return remove_outliers(points, self.cloud)

    def estimate(
        self,
        left: np.ndarray,
        right: np.ndarray,
        right_error: RightCameraError | None = None,
        start: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Estimate:
        """``right_error``: the pair's true calibration error, when the estimator is to be
        told it (``rig_correction``); None: the nominal rig is assumed, as a real system
        must. ``start``: a (position, body → world rotation) from elsewhere (a learned
        model): ICP also runs from there, and the fit with the smaller trimmed residual is
        kept (both fits see the same sensed points and keep the same number of pairs, so
        their residuals compare)."""
        expected = (self.rig.height, self.rig.width)
        for side, image in (("left", left), ("right", right)):
            if image.shape[:2] != expected:
                raise ValueError(
                    f"{side} image is {image.shape[1]}x{image.shape[0]}, "
                    f"the rig {self.rig.width}x{self.rig.height}"
                )
        began = time.perf_counter()
        rig = self.rig
        if right_error is not None and not right_error.is_nominal:
            right = to_nominal_orientation(self.rig, right_error, right)
            rig = scaled_rig(self.rig, right_error)
        disparity = disparity_map(left, right, self.sgbm)
        after_sgbm = time.perf_counter()
        sensed = self.sensed_cloud(disparity, left, rig)
        after_cloud = time.perf_counter()
        if len(sensed) < self.cloud.min_points:
            error = NoReceiverError(
                f"only {len(sensed)} sensed points nearer than {self.cloud.far_m} m"
            )
            # A refusal costs time too: a latency that skipped the failures would flatter.
            error.timings_ms = {
                "sgbm_ms": 1e3 * (after_sgbm - began),
                "cloud_ms": 1e3 * (after_cloud - after_sgbm),
                "icp_ms": 0.0,
                "total_ms": 1e3 * (after_cloud - began),
            }
            raise error
        masks = self.boom_masks(rig)
        guess = centroid_guess(sensed, self.model, self.viewpoint, rig, masks)
        _, start_translation = translation_search(
            sensed, self.model, guess, self.viewpoint, rig, masks
        )[0]
        fit = dict(viewpoint=self.viewpoint, params=self.icp_params, rig=rig, masks=masks)
        # A receiver rendered at its nominal attitude (no rotation noise) is fitted with the
        # attitude fixed: three degrees of freedom, not six.
        fixed = self.max_rotation_deg <= 0
        result = icp(sensed, self.model, start_translation, **fit, fixed_rotation=fixed)
        started_from = "search"
        if start is not None:
            position, rotation = (np.asarray(v, dtype=float) for v in start)
            learned = icp(sensed, self.model, position, **fit, fixed_rotation=fixed,
                          initial_rotation=None if fixed else rotation)  # fmt: skip
            if learned.rms_m < result.rms_m:
                result, start_translation, started_from = learned, position, "learned"
        rotation_deg = _angle_deg(result.rotation)
        low_confidence = len(sensed) < self.cloud.confident_points
        if rotation_deg > self.max_rotation_deg and self.max_rotation_deg > 0:
            # The receiver turns by the dataset's few degrees: a fit turned tens of degrees
            # has matched the wrong surfaces (with the boom hiding most of the receiver).
            result = icp(sensed, self.model, start_translation, **fit, fixed_rotation=True)
            low_confidence = True
        end = time.perf_counter()
        timings = {
            "sgbm_ms": 1e3 * (after_sgbm - began),
            "cloud_ms": 1e3 * (after_cloud - after_sgbm),
            "icp_ms": 1e3 * (end - after_cloud),
            "total_ms": 1e3 * (end - began),
        }
        return Estimate(
            result.translation,
            result.rotation,
            len(sensed),
            result,
            timings,
            rotation_deg,
            low_confidence,
            started_from,
        )


def _angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))

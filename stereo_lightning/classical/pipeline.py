"""The classical baseline end to end: SGBM → receiver point cloud → ICP → reference point.

One ``ClassicalEstimator`` per dataset (rig, model cloud, boom mask and parameters fixed);
``estimate(left, right)`` returns the position of the receiver's reference point and the time
each stage took.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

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
    SearchWindow,
    SGBMParams,
    disparity_map,
    point_cloud,
    untextured_mask,
    window_around,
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


@dataclass(frozen=True)
class SensedCloud:
    """What SGBM saw of the receiver: its points (N, 3) in the world frame, the rig they
    were triangulated through (the nominal one, or the told true rig) and what each stage
    took (``sgbm_ms``, ``cloud_ms``)."""

    points: np.ndarray
    rig: StereoRig
    timings_ms: dict[str, float]
    window: SearchWindow | None = None  # where SGBM looked (None: the whole image)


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
    # The free fit turned beyond the dataset's rotation noise (one of low_confidence's two
    # causes; the other is a cloud under CloudParams.confident_points).
    turned: bool = False


class ClassicalEstimator:
    model_voxel_m = 0.2
    # From a trusted start ICP only refines: 800 sensed points, one choice of the visible
    # surfaces, a 3-mm tolerance and 20 iterations kept the key-point hybrid's RMSE, median
    # and p95 on 200 test pairs (16.0, 7.0, 20.7 cm against 15.9, 7.0, 20.7 with the search's
    # settings) in half the fit's time (9.8 against 19.3 ms; docs/keypoints.md).
    refine_points = 800
    # A window (``window_margin_m``, a start's): SGBM matches the grey images and, for a
    # trusted start, every n-th row, n the least that keeps its work (pixels × disparities)
    # within window_max_cells, so a receiver at 12 m costs what one at 20 m does; a trusted
    # start's cloud keeps window_points before its outlier test (its refinement fits
    # refine_points of them). What each costs and gains: docs/keypoints.md, "Camera rate".
    window_max_cells = 6_000_000
    window_grey = True
    window_points = 1000
    # An untrusted start (flagged, or its σ beyond the trust bound) still bounds the search:
    # its window is grown by this many times the margin, and ICP searches the cloud there.
    untrusted_margin_factor = 3.0
    refine_tolerance_m = 3e-3
    refine_iterations = 20

    def __init__(
        self,
        rig: StereoRig,
        model: ModelCloud,
        sgbm: SGBMParams | None = None,
        cloud: CloudParams | None = None,
        icp_params: ICPParams | None = None,
        boom_dilate_px: int | None = None,
        max_rotation_deg: float = 15.0,
        window_margin_m: float | None = None,
    ):
        """``boom_dilate_px``: leave out the pixels the static boom covers, grown by this many
        (None: keep them; ``boom.boom_mask``); ``max_rotation_deg``: the largest plausible
        turn from the nominal attitude (from the dataset's rotation noise); a fit turned
        farther is replaced by a fixed-attitude fit, and 0 fixes the attitude from the start
        (a dataset without rotation noise); ``window_margin_m``: where a trusted start is
        given (``estimate(start=…, search=False)``), SGBM matches only the image box the
        receiver's model covers at that pose and the disparities up to its nearest point's,
        both grown by this margin (``stereo.window_around``); None: always the whole image."""
        if window_margin_m is not None and window_margin_m < 0:
            raise ValueError(f"window margin must be at least 0 m, not {window_margin_m}")
        self.window_margin_m = window_margin_m
        self.rig = rig
        # ICP's cost follows the model's size: one point per 20-cm voxel (8.6k of the 30k) was
        # measured as accurate (19.6 against 20.4 cm at 10 cm) and 12 % faster.
        self.model = downsample(model, self.model_voxel_m)
        self.sgbm = sgbm or SGBMParams()
        self.cloud = cloud or CloudParams()
        self.icp_params = icp_params or ICPParams()
        self.refine_params = replace(
            self.icp_params,
            tolerance_m=max(self.icp_params.tolerance_m, self.refine_tolerance_m),
            tolerance_rad=max(self.icp_params.tolerance_rad, self.refine_tolerance_m / 10),
            max_iterations=min(self.icp_params.max_iterations, self.refine_iterations),
            visibility_rounds=1,
        )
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
        self, disparity: np.ndarray, left: np.ndarray, rig: StereoRig | None = None,
        max_points: int | None = None, window: SearchWindow | None = None,
    ) -> np.ndarray:  # fmt: skip
        """``max_points``: the subsample kept before the outlier test (default the cloud's);
        ``window``: where SGBM matched (``disparity`` is NaN elsewhere), so that the masks and
        the cloud are made of that box alone, with the same points as from the whole image."""
        rig = rig or self.rig
        max_points = max_points or self.cloud.max_points
        (r0, r1), (c0, c1) = (
            (window.rows, window.cols) if window else ((0, rig.height), (0, rig.width))
        )
        r1, c1 = min(r1, rig.height), min(c1, rig.width)  # as disparity_map clips the window
        box = ((r0, r1), (c0, c1))
        disparity = disparity[r0:r1, c0:c1]
        exclude = untextured_mask(left, self.sgbm.block_size, self.cloud.min_gradient, box)
        masks = self.boom_masks(rig)
        if masks is not None:
            left_boom, right_boom = masks
            exclude |= left_boom[r0:r1, c0:c1] | matches_in_mask(disparity, right_boom, (r0, c0))
        points, _ = point_cloud(disparity, rig, self.cloud.far_m, exclude, (r0, c0))
        if len(points) > max_points:
            rng = np.random.default_rng(self.cloud.seed)
            points = points[rng.choice(len(points), max_points, replace=False)]
        return remove_outliers(points, self.cloud)

    def _fit(self, sensed, rig, start, search: bool) -> tuple[ICPResult, float, bool, str]:
        """ICP from the translation search (``search``) and from ``start``, keeping the
        smaller trimmed residual; a fit turned beyond the dataset's noise is redone with
        the attitude fixed (and says so: ``turned``). Returns the fit, its turn from the
        nominal attitude, ``turned`` and which start it kept. Without the search the start
        is trusted: ICP runs from it alone with ``refine_params``, on at most
        ``refine_points`` of the sensed points (near the answer that costs nothing
        measurable, docs/keypoints.md)."""
        masks = self.boom_masks(rig)
        params = self.icp_params if search else self.refine_params
        if not search and len(sensed) > self.refine_points:
            rng = np.random.default_rng(self.cloud.seed)
            sensed = sensed[rng.choice(len(sensed), self.refine_points, replace=False)]
        # A receiver rendered at its nominal attitude (no rotation noise) is fitted with the
        # attitude fixed: three degrees of freedom, not six.
        fixed = self.max_rotation_deg <= 0
        params = replace(params, fixed_rotation=fixed)
        fit = dict(viewpoint=self.viewpoint, params=params, rig=rig, masks=masks)
        result, started_from = None, "search"
        if search:
            guess = centroid_guess(sensed, self.model, self.viewpoint, rig, masks)
            _, start_translation = translation_search(
                sensed, self.model, guess, self.viewpoint, rig, masks
            )[0]
            result = icp(sensed, self.model, start_translation, **fit)
        if start is not None:
            position, rotation = (np.asarray(v, dtype=float) for v in start)
            learned = icp(sensed, self.model, position, **fit,
                          initial_rotation=None if fixed else rotation)  # fmt: skip
            if result is None or learned.rms_m < result.rms_m:
                result, start_translation, started_from = learned, position, "learned"
        rotation_deg = _angle_deg(result.rotation)
        turned = rotation_deg > self.max_rotation_deg and self.max_rotation_deg > 0
        if turned and search:  # a trusted start that turned is searched afresh (estimate)
            # The receiver turns by the dataset's few degrees: a fit turned tens of degrees
            # has matched the wrong surfaces (with the boom hiding most of the receiver).
            turned_fit = {**fit, "params": replace(params, fixed_rotation=True)}
            result = icp(sensed, self.model, start_translation, **turned_fit)
        return result, rotation_deg, turned, started_from

    def estimate(
        self,
        left: np.ndarray,
        right: np.ndarray,
        right_error: RightCameraError | None = None,
        start: tuple[np.ndarray, np.ndarray] | None = None,
        search: bool = True,
    ) -> Estimate:
        """``right_error``: the pair's true calibration error, when the estimator is to be
        told it (``rig_correction``); None: the nominal rig is assumed, as a real system
        must. ``start``: a (position, body → world rotation) from elsewhere (a learned
        model): ICP also runs from there, and the fit with the smaller trimmed residual is
        kept (both fits see the same sensed points and keep the same number of pairs, so
        their residuals compare). ``search=False`` trusts the start (the learned model did
        not flag it): ICP runs from it alone, the search only if that fit turns implausibly;
        the hybrid's fast path (classical.hybrid). With a ``window_margin_m`` SGBM matches
        only the start's window (``search_window``: wider for an untrusted start).
        ``sense`` then ``fit`` in one call."""
        window = None if start is None else self.search_window(start, trusted=not search)
        cap = self.window_points if window is not None and not search else None
        return self.fit(self.sense(left, right, right_error, window, cap), start, search)

    def search_window(
        self, start: tuple[np.ndarray, np.ndarray], trusted: bool = True,
        margin_m: float | None = None,
    ) -> SearchWindow | None:  # fmt: skip
        """Where SGBM need look for the receiver at ``start`` (position, body → world
        rotation), grown by ``margin_m`` (default ``window_margin_m``, and
        ``untrusted_margin_factor`` times it where the start is not ``trusted``); None
        without a ``window_margin_m`` (the whole image)."""
        if self.window_margin_m is None:
            return None
        position, rotation = (np.asarray(v, dtype=float) for v in start)
        world = self.model.points @ rotation.T + position
        if margin_m is None:
            factor = 1.0 if trusted else self.untrusted_margin_factor
            margin_m = self.window_margin_m * factor
        window = window_around(self.rig, world, margin_m, self.sgbm.block_size)
        if window is None:
            return None
        # A start nearer than the dataset's range searches no more than the whole image does.
        disparities = min(window.num_disparities, self.sgbm.num_disparities)
        window = replace(window, num_disparities=disparities, grey=self.window_grey)
        # Skipping rows thins the cloud the search needs (a test pair's search on every third
        # row of the wide window ended 11 cm off, on every row 1 cm): an untrusted start's
        # window keeps them all.
        return window.within(self.window_max_cells) if trusted else window

    def sense(
        self,
        left: np.ndarray,
        right: np.ndarray,
        right_error: RightCameraError | None = None,
        window: SearchWindow | None = None,
        max_points: int | None = None,
    ) -> SensedCloud:
        """SGBM (in ``window`` only, if given) and the receiver's sensed cloud, subsampled to
        ``max_points`` before its outlier test (default the cloud's ``max_points``; a trusted
        start's refinement needs ``window_points``); NoReceiverError where it is too thin to
        fit. Apart from ``fit`` so that a caller can run it beside a learned model (it needs
        neither the start nor the GIL for most of its time)."""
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
        disparity = disparity_map(left, right, self.sgbm, window)
        after_sgbm = time.perf_counter()
        points = self.sensed_cloud(disparity, left, rig, max_points, window)
        after_cloud = time.perf_counter()
        timings = {
            "sgbm_ms": 1e3 * (after_sgbm - began),
            "cloud_ms": 1e3 * (after_cloud - after_sgbm),
        }
        if len(points) < self.cloud.min_points:
            error = NoReceiverError(
                f"only {len(points)} sensed points nearer than {self.cloud.far_m} m"
            )
            # A refusal costs time too: a latency that skipped the failures would flatter.
            error.timings_ms = {**timings, "icp_ms": 0.0, "total_ms": sum(timings.values())}
            raise error
        return SensedCloud(points, rig, timings, window)

    def fit(
        self,
        sensed: SensedCloud,
        start: tuple[np.ndarray, np.ndarray] | None = None,
        search: bool = True,
    ) -> Estimate:
        """ICP of the model onto a sensed cloud (``estimate`` says what ``start`` and
        ``search`` do); the timings are the cloud's stages and this one's."""
        began = time.perf_counter()
        points, rig = sensed.points, sensed.rig
        result, rotation_deg, turned, started_from = self._fit(
            points, rig, start, search=search or start is None
        )
        if turned and not search and start is not None and sensed.window is None:
            # The trusted start led ICP astray: the pair gets the whole search as well, as
            # an untrusted start does. Not in a window: it holds the start's box alone, and
            # the search there took 70–190 ms a pair to end flagged all the same, so the
            # learned estimate answers (the hybrid's rule).
            result, rotation_deg, turned, started_from = self._fit(points, rig, start, True)
        # Few sensed points (the boom hides most of it) or a fit turned implausibly: the
        # prediction is kept, flagged.
        low_confidence = turned or len(points) < self.cloud.confident_points
        icp_ms = 1e3 * (time.perf_counter() - began)
        timings = {**sensed.timings_ms, "icp_ms": icp_ms}
        timings["total_ms"] = sum(timings.values())
        return Estimate(
            result.translation,
            result.rotation,
            len(points),
            result,
            timings,
            rotation_deg,
            low_confidence,
            started_from,
            turned,
        )


def _angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))

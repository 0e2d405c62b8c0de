"""From a network's heat maps to poses: decode each landmark in both images, triangulate the
pairs through the rig, fit the family's template, or fit it in one image where the other does
not see the receiver (docs/keypoints.md). Shared by the training task (validation, test,
predict) and the live pair predictor, so both give the same answer.
"""

from __future__ import annotations

import numpy as np
import torch

from stereo_lightning.keypoints.geometry import (
    CONSENSUS_SIGMAS,
    consensus,
    fit_pose,
    level_start,
    refine_pose,
    reprojection_cost,
    triangulate,
)
from stereo_lightning.keypoints.heatmaps import decode
from stereo_lightning.keypoints.landmarks import template
from stereo_lightning.keypoints.one_view import DEFAULT_RULE, OneImageRule, one_image_instead
from stereo_lightning.studio.camera import StereoRig

# Where no pose can be fitted (fewer than 3 landmarks seen in both images, and too few in
# either alone) the estimate is the ray through the image centre at this depth: counted in
# every metric, never dropped…
FALLBACK_RANGE_M = 16.0
# …and its σ: wide enough to say "not seen" (a prediction file's σ must be finite).
FALLBACK_SIGMA_M = 10.0
# A triangulated landmark outside this depth range is a mismatch between the two images (an
# untrained network's, or a wrong peak): left out of the fit.
PLAUSIBLE_DEPTH_M = (1.0, 500.0)
# A fit turned beyond the rotation noise is kept, flagged, with its σ widened this much: the
# heat maps' spread does not see a wrong peak, the flag does. Chosen on the 813-pair model's
# validation split as the largest factor that keeps 2σ coverage at 90 % after calibration
# (1: 90.5 %, 2: 92.5 %, 3: 91.4 %, 5: 89.4 %), where it takes the RMSE of the tenth it is
# surest of from 1.06 m to 0.19 m (docs/keypoints.md).
FLAGGED_SIGMA_FACTOR = 3.0


class KeypointGeometry:
    """``poses(heat, offsets)`` for a network's outputs on N pairs (the N left images, then
    the N right ones) → position (N, 3) m, attitude (N, 3) deg, σ (N, 3) m, the number of
    landmarks each fit used (N,), the ``images`` it came from (N,: 2, 1 where one image
    answered, 0 for no fit) and ``low_confidence`` (N,): no fit, or a fit turned beyond
    ``max_attitude_deg`` on some axis (the dataset's rotation noise), the rule SGBM + ICP
    flags itself by. On the 813-pair model's 500 test pairs that rule flagged all 24 errors
    above 2 m (160 pairs in all; docs/keypoints.md)."""

    def __init__(self, rig: StereoRig, family, input_size: tuple[int, int], stride: int,
                 min_confidence: float = 0.1, max_attitude_deg: float | None = None,
                 consensus_sigmas: float | None = CONSENSUS_SIGMAS,
                 one_image: OneImageRule | None = DEFAULT_RULE):  # fmt: skip
        """``family``: one receiver family's name, or several (a model trained on a set that
        mixes them: heat map k is landmark k of whichever family a pair shows).
        ``consensus_sigmas``: the landmarks one rigid pose must explain before the fit
        (``geometry.consensus``); None fits every detected landmark. ``one_image``: when one
        image's fit answers instead (``keypoints.one_view``); None: never."""
        self.rig, self.stride, self.min_confidence = rig, stride, min_confidence
        self.consensus_sigmas, self.one_image = consensus_sigmas, one_image
        self.max_attitude_deg = max_attitude_deg
        names = [family] if isinstance(family, str) else list(family)
        self.bodies = {name: np.asarray(template(name)[1], dtype=float) for name in names}
        self.body = self.bodies[names[0]]
        width, height = input_size
        # Pixels at the network's input size → pixels of the rig's images.
        self.scale = np.array([rig.width / width, rig.height / height])

    def turned_too_far(self, pose) -> bool:
        """Whether a fit is turned beyond ``max_attitude_deg`` on some axis (never, unset)."""
        limit = self.max_attitude_deg
        return limit is not None and limit > 0 and bool(np.abs(pose.attitude_deg).max() > limit)

    def poses(self, heat: torch.Tensor, offsets: torch.Tensor, rigs=None,
              families=None) -> dict[str, np.ndarray]:  # fmt: skip
        """``rigs``: one rig per pair to triangulate through (each pair's true rig, a drifted
        right camera's included); None: every pair through the nominal one. ``families``: each
        pair's receiver family (a set that mixes them); None: the first family's template."""
        decoded = decode(heat, offsets, self.stride)
        pixels, confidence, sigma = (t.detach().cpu().double().numpy() for t in decoded)
        pixels, sigma = pixels * self.scale, sigma * self.scale.mean()
        n = len(pixels) // 2

        def pairs(values):  # (2N, K, …) left images then right → (N, 2, K, …)
            return np.stack([values[:n], values[n:]], axis=1)

        return self.fit_detections(pairs(pixels), pairs(confidence), pairs(sigma), rigs, families)

    def fit_detections(self, pixels, confidence, sigma_px, rigs=None,
                       families=None) -> dict[str, np.ndarray]:  # fmt: skip
        """The poses of N pairs from their decoded landmarks in the rig's pixels: ``pixels``
        (N, 2, K, 2), ``confidence`` and ``sigma_px`` (N, 2, K), side 0 the left image."""
        n = len(pixels)
        found = {
            "position": np.tile([FALLBACK_RANGE_M, 0.0, 0.0], (n, 1)),
            "attitude": np.zeros((n, 3)),
            "sigma": np.full((n, 3), FALLBACK_SIGMA_M),
            "used": np.zeros(n, dtype=int),
            "low_confidence": np.ones(n, dtype=bool),
        }
        found["images"] = np.zeros(n, dtype=int)  # 2: the stereo fit, 1: one image's, 0: none
        for i in range(n):
            body = self.body if families is None else self.bodies[families[i]]
            k = len(body)  # a family with fewer landmarks leaves the last heat maps unused
            rig = self.rig if rigs is None else rigs[i]
            detected, spread = pixels[i, :, :k], sigma_px[i, :, :k]
            seen_in = confidence[i, :, :k] > self.min_confidence  # (2, k): each image's
            pose = self._stereo_pose(rig, body, detected, spread, seen_in.all(axis=0))
            alone = None
            if self.one_image is not None:
                alone = one_image_instead(self.one_image, rig, body, detected, spread, seen_in,
                                          pose)  # fmt: skip
            if alone is not None:
                pose = alone
            if pose is None:
                continue
            found["position"][i], found["attitude"][i] = pose.position, pose.attitude_deg
            found["sigma"][i], found["used"][i] = pose.sigma_m, pose.used
            found["images"][i] = 1 if alone is not None else 2
            flagged = self.turned_too_far(pose)
            found["low_confidence"][i] = flagged
            if flagged:
                found["sigma"][i] *= FLAGGED_SIGMA_FACTOR
        return found

    def _stereo_pose(self, rig, body, detected, spread, seen):
        """The pose from the landmarks ``seen`` (k,) in both images: triangulated, the
        consensus, the rigid fit, the refinement in both images; None: fewer than three."""
        points, covariances = triangulate(rig, detected[0], detected[1], spread.T)
        seen = seen & (points[:, 0] > PLAUSIBLE_DEPTH_M[0]) & (points[:, 0] < PLAUSIBLE_DEPTH_M[1])
        seen = consensus(rig, body, points, detected, spread, seen, self.consensus_sigmas)
        try:
            pose = fit_pose(body, points, covariances, use=seen)
        except ValueError:  # fewer than three landmarks in both images
            return None
        # From the triangulated fit to the pose that best reprojects into both images.
        used = seen & np.isfinite(points).all(axis=1)
        pose = refine_pose(rig, body, detected, spread, used, pose)
        if self.turned_too_far(pose):
            # A rigid fit can turn the template into a wrong basin (a flip the refinement
            # cannot leave); the same landmarks from the unturned start, where they reproject
            # better, are the answer instead.
            start = level_start(body, points, covariances, used)
            level = refine_pose(rig, body, detected, spread, used, start)
            costs = [reprojection_cost(rig, body, detected, spread, used, fit)
                     for fit in (pose, level)]  # fmt: skip
            if level is not start and costs[1] < costs[0]:
                pose = level
        return pose

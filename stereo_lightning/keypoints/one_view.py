"""A pose from one image's landmarks, where the other image does not see the receiver.

Past 40 m the receiver is a small target near the frame's lower edge, and the boom's fairing
or the frame's edge can hide it from one camera while the other sees it whole. The network
still answers in the hidden image (it places every landmark somewhere, often with a confident
peak on the boom), so the stereo consensus keeps a handful of landmarks that happen to agree,
and the fit lands metres off: these few pairs were the 12–50 m hybrid's gross errors
(docs/keypoints.md, "One image"). The template's reprojection into the image that sees it
fixes the pose on its own, if less sharply in depth (the apparent size, not the disparity):
a level start placed by linear least squares, then the two-view refinement with the other
image's rows weighted out, then the landmarks it reprojects within ``INLIER_SIGMAS`` fitted
again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereo_lightning.keypoints.geometry import (
    PoseFit,
    projection_matrix,
    refine_pose,
    whitened_residuals,
)
from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig

# A one-image pose needs more landmarks than a stereo one: six unknowns from their pixels
# alone, and enough left over to tell a wrong peak.
MIN_LANDMARKS = 5
# A landmark reprojected within this many of its σ belongs to the one-image fit.
INLIER_SIGMAS = 3.0


def level_one_view_start(rig: StereoRig, template_points, pixels, sigma_px, use,
                         side: int) -> PoseFit | None:  # fmt: skip
    """The template unturned, at the translation that best reprojects the ``use`` landmarks
    (K,) onto their detections ``pixels`` (K, 2) in image ``side`` (0 left, 1 right): each
    detection gives two equations linear in the translation, (P₀ − u P₂)·(q + t, 1) = 0 and
    (P₁ − v P₂)·(q + t, 1) = 0, each over its σ. None where they do not fix it in front."""
    camera = projection_matrix(rig, (LEFT, RIGHT)[side])
    body = np.asarray(template_points, dtype=float)[use]
    seen = np.asarray(pixels, dtype=float)[use]
    weight = 1.0 / np.maximum(np.asarray(sigma_px, dtype=float)[use], 1e-6)
    rows = np.concatenate([camera[0] - seen[:, :1] * camera[2],
                           camera[1] - seen[:, 1:] * camera[2]])  # fmt: skip
    weights = np.concatenate([weight, weight])[:, None]
    homogeneous = np.hstack([np.concatenate([body, body]), np.ones((2 * len(body), 1))])
    a = rows[:, :3] * weights
    b = -np.sum(rows * homogeneous, axis=1) * weights[:, 0]
    translation, *_ = np.linalg.lstsq(a, b, rcond=None)
    in_front = (homogeneous[: len(body), :3] + translation) @ camera[2, :3] + camera[2, 3] > 0
    if not (np.isfinite(translation).all() and in_front.all()):
        return None
    return PoseFit(translation, np.eye(3), np.zeros((3, 3)), 0.0, 0.0, len(body))


def fit_one_view(rig: StereoRig, template_points, pixels, sigma_px, use,
                 side: int) -> PoseFit | None:  # fmt: skip
    """The pose from image ``side``'s detections alone: ``pixels`` (2, K, 2) and ``sigma_px``
    (2, K) as for ``refine_pose``, ``use`` (K,) the landmarks that image sees. Its ``used``
    counts the landmarks the pose reprojects within ``INLIER_SIGMAS``; None where fewer than
    ``MIN_LANDMARKS`` are seen or stay."""
    use = np.asarray(use, dtype=bool).copy()
    for _ in range(2):  # fit, keep what it explains, fit those again
        if use.sum() < MIN_LANDMARKS:
            return None
        start = level_one_view_start(rig, template_points, pixels[side], sigma_px[side], use,
                                     side)  # fmt: skip
        if start is None:
            return None
        per_image = np.zeros((2, len(use)), dtype=bool)
        per_image[side] = use
        pose = refine_pose(rig, template_points, pixels, sigma_px, per_image, start)
        if pose is start:  # no well-posed refinement: the level start has no σ
            return None
        inliers = use & (whitened_residuals(rig, template_points, pixels, sigma_px, pose)[side]
                         <= INLIER_SIGMAS)  # fmt: skip
        if (inliers == use).all():
            break
        use = inliers
    if use.sum() < MIN_LANDMARKS:
        return None
    return PoseFit(pose.position, pose.rotation, pose.position_covariance,
                   pose.rotation_sigma_deg, pose.residual_m, int(use.sum()))  # fmt: skip


@dataclass(frozen=True)
class OneImageRule:
    """When one image's fit replaces the stereo one: it explains ``more_landmarks`` more than
    the stereo consensus kept, or the stereo fit's ‖σ‖ is ``sigma_factor`` times its own (two
    images pin a pose at least as well as one, so a stereo σ above one image's is the
    variance factor saying the two disagree). The defaults were chosen on the validation
    splits of the 12–20 m and 12–50 m sets (val and val_offline) as the fewest landmarks at
    which none of the four got worse than the stereo fit alone, with
    ``scripts/keypoint_one_image_sweep.py`` (docs/keypoints.md, "One image")."""

    more_landmarks: int = 5
    sigma_factor: float = 1.5


# The rule the estimator answers by.
DEFAULT_RULE = OneImageRule()


def one_image_instead(rule: OneImageRule, rig: StereoRig, template_points, pixels, sigma_px,
                      seen, stereo: PoseFit | None) -> PoseFit | None:  # fmt: skip
    """One image's pose where ``rule`` says it should answer instead of ``stereo`` (the
    stereo fit; None where there was none); None where the stereo fit stands. ``seen``
    (2, K): the landmarks each image sees. Of the two images' fits, the one that explains the
    most landmarks or, within one of that, the sharper.

    Only where it could win is it fitted, to keep the pair's time: no stereo fit, an image
    that sees ``rule.more_landmarks`` more than the consensus kept, or a stereo fit whose
    residuals scaled its σ up."""
    seen = np.asarray(seen, dtype=bool)
    if stereo is not None:
        outnumbered = seen.sum(axis=1).max() >= stereo.used + rule.more_landmarks
        if not (outnumbered or stereo.variance_factor > 1.0):
            return None
    fits = [fit_one_view(rig, template_points, pixels, sigma_px, seen[side], side)
            for side in (0, 1)]  # fmt: skip
    fits = [fit for fit in fits if fit is not None]
    if not fits:
        return None
    most = max(fit.used for fit in fits)
    best = min((fit for fit in fits if fit.used >= most - 1), key=_spread)
    if (stereo is None or stereo.used + rule.more_landmarks <= best.used
            or _spread(stereo) > rule.sigma_factor * _spread(best)):  # fmt: skip
        return best
    return None


def _spread(fit: PoseFit) -> float:
    return float(np.linalg.norm(fit.sigma_m))

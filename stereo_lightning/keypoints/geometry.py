"""From key points in two images to the receiver's pose and its σ (numpy only).

    labels = project_landmarks(rig, position, attitude_deg, template_points)
    points, covariances = triangulate(rig, left_px, right_px, sigma_px)
    use = consensus(rig, template_points, points, pixels, sigma_px, seen)
    pose = fit_pose(template_points, points, covariances, use=use)
    pose = refine_pose(rig, template_points, pixels, sigma_px, use, pose)

Triangulation is the linear (DLT) two-view solution through each camera's own pose, so it is
exact for any rig the dataset records: the nominal one, or a drifted right camera's true pose
(``Dataset.true_rig``). The pose is the weighted least-squares rigid motion of the family's
template onto the triangulated points (Kabsch, weights from each point's covariance); the
template's origin is the label's reference point, so the translation is the label position.
σ is carried to first order: pixel σ → each point's covariance (the triangulation's
Jacobian) → the pose's covariance (the fit's Jacobian). The triangulation's Jacobian is taken
by central differences of the DLT solution (eight batched SVDs per pair), the fit's in closed
form (``pose_jacobian``). ``consensus`` first leaves out the landmarks no rigid pose of the
template explains with the rest (RANSAC over every triple); ``refine_pose`` then fits the
template's reprojection in both images (``keypoints.estimator`` chains them).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from stereo_lightning.rotations import euler_to_matrix, matrix_to_euler
from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig

_STEP_PX = 1e-3  # central-difference step in pixels

# Written into every key-point prediction file (``KeypointTask.prediction_metadata``); the
# pipelines predict again where a file holds another, so that a change in what the geometry
# answers reaches every report. "2": the consensus before the fit; "3": a fit turned beyond
# the rotation noise tried again from the unturned start; "4": one image's fit where the other
# does not see the receiver (``keypoints.one_view``).
GEOMETRY_VERSION = "4"
GEOMETRY_METADATA_KEY = "stereo_lightning.keypoint_geometry"


@dataclass(frozen=True)
class LandmarkLabels:
    """Where each landmark of one pair lands: pixels (2, K, 2) for (left, right), depth along
    each camera's axis (2, K) and whether it projects inside each image (2, K)."""

    pixels: np.ndarray
    depth: np.ndarray
    inside: np.ndarray


@dataclass(frozen=True)
class PoseFit:
    position: np.ndarray  # (3,) the label point, metres
    rotation: np.ndarray  # (3, 3) body → world
    position_covariance: np.ndarray  # (3, 3) m²
    rotation_sigma_deg: float  # 1σ of the turn, degrees (the rotation's covariance, summed)
    residual_m: float  # weighted RMS distance of template to points after the fit
    used: int  # landmarks that took part
    # χ² of the fit's residuals over its degrees of freedom, where above 1 (the factor the
    # covariance was scaled up by): how much more the landmarks disagree than their σ allow.
    variance_factor: float = 1.0

    @property
    def attitude_deg(self) -> np.ndarray:
        return matrix_to_euler(self.rotation)

    @property
    def sigma_m(self) -> np.ndarray:
        return np.sqrt(np.diag(self.position_covariance))


def world_points(position, attitude_deg, body_points) -> np.ndarray:
    """Body-frame points (K, 3) of a receiver at ``position`` with ``attitude_deg``."""
    rotation = euler_to_matrix(np.asarray(attitude_deg, dtype=float))
    return np.asarray(position, dtype=float) + np.asarray(body_points, dtype=float) @ rotation.T


def project_landmarks(rig: StereoRig, position, attitude_deg, body_points) -> LandmarkLabels:
    """Each landmark's pixels in both images of ``rig`` (give the pair's true rig)."""
    world = world_points(position, attitude_deg, body_points)
    pixels, depths, inside = [], [], []
    for side in (LEFT, RIGHT):
        uv, depth = rig.project(world, side)
        pixels.append(uv)
        depths.append(depth)
        inside.append(rig.in_image(world, side))
    return LandmarkLabels(np.stack(pixels), np.stack(depths), np.stack(inside))


def projection_matrix(rig: StereoRig, side: str) -> np.ndarray:
    """3×4 P = K [Rᵀ | −Rᵀ c] of one camera (R camera-to-world, c its centre)."""
    rotation, centre = rig.rotation(side), rig.centre(side)
    return rig.K @ np.hstack([rotation.T, (-rotation.T @ centre)[:, None]])


def _dlt(p_left: np.ndarray, p_right: np.ndarray, left: np.ndarray, right: np.ndarray):
    """(..., 3) points from (..., 2) pixel pairs: the null vector of the 4×4 DLT system."""
    rows = np.stack(
        [
            left[..., :1] * p_left[2] - p_left[0],
            left[..., 1:2] * p_left[2] - p_left[1],
            right[..., :1] * p_right[2] - p_right[0],
            right[..., 1:2] * p_right[2] - p_right[1],
        ],
        axis=-2,
    )
    _, _, vt = np.linalg.svd(rows)
    homogeneous = vt[..., -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):  # rays that meet at infinity
        return homogeneous[..., :3] / homogeneous[..., 3:]


def triangulate(rig: StereoRig, left_px, right_px, sigma_px=None) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) world points from matched (K, 2) pixels of the two images, and their (K, 3, 3)
    covariances from per-point pixel σ ``sigma_px`` ((K,) or (K, 2) for left and right; the
    same σ in u and v); zero covariances without σ."""
    left, right = np.asarray(left_px, dtype=float), np.asarray(right_px, dtype=float)
    p_left, p_right = projection_matrix(rig, LEFT), projection_matrix(rig, RIGHT)
    count = len(left)
    covariances = np.zeros((count, 3, 3))
    if sigma_px is None:
        return _dlt(p_left, p_right, left, right), covariances
    sigma = np.broadcast_to(np.asarray(sigma_px, dtype=float).reshape(count, -1), (count, 2))
    # The points and the central differences of the Jacobian in one batched solve: each
    # 4×4 system is solved on its own all the same, nine calls' overhead saved.
    steps = np.zeros((9, 1, 4))  # none, then +/- a step in u_left, v_left, u_right, v_right
    for k in range(4):
        steps[1 + 2 * k, 0, k], steps[2 + 2 * k, 0, k] = _STEP_PX, -_STEP_PX
    solved = _dlt(p_left, p_right, left + steps[:, :, :2], right + steps[:, :, 2:])
    points = solved[0]
    jacobian = np.empty((count, 3, 4))
    for k in range(4):
        jacobian[:, :, k] = (solved[1 + 2 * k] - solved[2 + 2 * k]) / (2 * _STEP_PX)
    variances = np.repeat(sigma**2, 2, axis=1)  # (K, 4): σ_left², σ_left², σ_right², σ_right²
    covariances = np.einsum("kij,kj,klj->kil", jacobian, variances, jacobian)
    return points, covariances


def point_weights(covariances: np.ndarray) -> np.ndarray:
    """Isotropic weights 1 / trace(Σ) (1 where no covariance is known)."""
    trace = np.trace(covariances, axis1=-2, axis2=-1)
    return np.where(trace > 0, 1.0 / np.where(trace > 0, trace, 1.0), 1.0)


def _kabsch(template_points, points, weights) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising Σ w ‖R q + t − x‖² (a proper rotation)."""
    w = weights / weights.sum()
    q_mean, x_mean = w @ template_points, w @ points
    cross = (template_points - q_mean).T @ ((points - x_mean) * w[:, None])
    u, _, vt = np.linalg.svd(cross)
    flip = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, 1.0, flip]) @ u.T
    return rotation, x_mean - rotation @ q_mean


def _rotation_vector(rotation: np.ndarray) -> np.ndarray:
    angle = np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                     rotation[1, 0] - rotation[0, 1]]) / (2 * np.sin(angle))  # fmt: skip
    return angle * axis


def variance_factor(residuals: np.ndarray, covariances: np.ndarray, weights: np.ndarray) -> float:
    """How much more the fit's residuals (K, 3) spread than their covariances (K, 3, 3) allow,
    in the fit's own weighted metric: Σ w|r|² over Σ w·tr(Σ), with the 6 degrees of freedom
    the fit takes; at least 1 (1 where there are no covariances or no redundancy)."""
    count = residuals.size
    expected = float(np.sum(weights * np.trace(covariances, axis1=1, axis2=2)))
    if count <= 6 or expected <= 0:
        return 1.0
    found = float(np.sum(weights * np.sum(residuals**2, axis=1)))
    return max(1.0, found / expected * count / (count - 6))


def _cross_matrix(vectors: np.ndarray) -> np.ndarray:
    """(..., 3) → (..., 3, 3) with [a]ₓ b = a × b."""
    x, y, z = vectors[..., 0], vectors[..., 1], vectors[..., 2]
    zero = np.zeros_like(x)
    return np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                     np.stack([-y, x, zero], -1)], -2)  # fmt: skip


def pose_jacobian(template_points, rotation, weights) -> np.ndarray:
    """(6, 3K) d(translation, rotation vector) / d(every point coordinate) of the weighted
    Kabsch fit, to first order (Gauss–Newton: the residuals' own curvature left out, which
    at centimetres of residual over a span of metres is nothing).

    A small turn ω of the fit (R → exp([ω]ₓ)·R) moves each centred template point p_k =
    R(q_k − q̄) by ω × p_k, so the normal equations give ω = A⁻¹ Σ w_k p_k × δx_k with
    A = Σ w_k (|p_k|² I − p_k p_kᵀ), and t = x̄ − R q̄ moves by Σ w_k δx_k + [R q̄]ₓ ω.
    Closed form, where central differences took 6K Kabsch fits (80 % of a pair's geometry)."""
    w = weights / weights.sum()
    q_mean = w @ template_points
    centred = (template_points - q_mean) @ rotation.T  # p_k
    normal = np.einsum("k,kij->ij", w, np.einsum("ki,ki->k", centred, centred)[:, None, None]
                       * np.eye(3) - centred[:, :, None] * centred[:, None, :])  # fmt: skip
    turn = np.linalg.inv(normal)
    per_point_turn = turn @ (w[:, None, None] * _cross_matrix(centred))  # (K, 3, 3)
    per_point_shift = (
        w[:, None, None] * np.eye(3) + _cross_matrix(rotation @ q_mean) @ per_point_turn
    )
    jacobian = np.concatenate([per_point_shift, per_point_turn], axis=1)  # (K, 6, 3)
    return jacobian.transpose(1, 0, 2).reshape(6, -1)


def fit_pose(template_points, points, covariances=None, use=None) -> PoseFit:
    """The rigid motion of the template (K, 3) onto triangulated points (K, 3), weighted by
    their covariances (K, 3, 3); ``use`` (K,) bool leaves out undetected landmarks."""
    template_points = np.asarray(template_points, dtype=float)
    points = np.asarray(points, dtype=float)
    count = len(points)
    covariances = np.zeros((count, 3, 3)) if covariances is None else np.asarray(covariances)
    use = np.ones(count, dtype=bool) if use is None else np.asarray(use, dtype=bool)
    use = use & np.isfinite(points).all(axis=1)  # a new array: the caller's mask stays as given
    if use.sum() < 3:
        raise ValueError(f"a pose needs 3 landmarks or more, got {int(use.sum())}")
    q, x, cov = template_points[use], points[use], covariances[use]
    weights = point_weights(cov)
    rotation, translation = _kabsch(q, x, weights)
    fitted = q @ rotation.T + translation
    residual = float(np.sqrt(np.sum(weights * np.sum((fitted - x) ** 2, axis=1)) / weights.sum()))

    jacobian = pose_jacobian(q, rotation, weights)
    blocks = np.zeros((x.size, x.size))
    for k in range(len(x)):
        blocks[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = cov[k]
    pose_covariance = jacobian @ blocks @ jacobian.T
    # A wrong peak is as sharp as a right one, so the heat maps' spreads alone can be sure of
    # a wrong pose. What gives it away is the template not fitting: the a-posteriori variance
    # factor (χ² of the fit's residuals over its degrees of freedom) scales the covariance up
    # where the landmarks disagree more than their spreads allow, never down.
    factor = variance_factor(fitted - x, cov, weights)
    pose_covariance = pose_covariance * factor
    rotation_sigma = float(np.degrees(np.sqrt(np.trace(pose_covariance[3:, 3:]))))
    return PoseFit(translation, rotation, pose_covariance[:3, :3], rotation_sigma, residual,
                   int(use.sum()), factor)  # fmt: skip


# A landmark belongs to the consensus where the pose of the best three-landmark fit reprojects
# it within this many of its own σ of its detection, in both images. A wrong peak is tens of
# pixels off (another part of the airframe, the boom, a mate in the other image); the depth
# noise of a three-point fit moves the right ones a few pixels. Chosen on the validation
# splits with scripts/keypoint_consensus_sweep.py (docs/keypoints.md, "The consensus").
CONSENSUS_SIGMAS = 2.0


def _kabsch_batch(template_points: np.ndarray, points: np.ndarray):
    """Unweighted R (S, 3, 3), t (S, 3) of S small fits of (S, m, 3) template points onto
    (S, m, 3) points, each a proper rotation (``_kabsch`` for one weighted fit)."""
    q_mean, x_mean = template_points.mean(axis=1), points.mean(axis=1)
    cross = np.einsum("smi,smj->sij", template_points - q_mean[:, None],
                      points - x_mean[:, None])  # fmt: skip
    u, _, vt = np.linalg.svd(cross)
    flip = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    fix = np.ones((len(cross), 3))
    fix[:, 2] = np.where(flip == 0, 1.0, flip)
    rotation = np.swapaxes(vt, 1, 2) @ (fix[:, :, None] * np.swapaxes(u, 1, 2))
    return rotation, x_mean - np.einsum("sij,sj->si", rotation, q_mean)


def consensus(rig: StereoRig, template_points, points, pixels, sigma_px, use,
              sigmas: float | None = CONSENSUS_SIGMAS) -> np.ndarray:  # fmt: skip
    """Which of the ``use`` landmarks one rigid pose explains (RANSAC, every triple tried).

    Each triple of triangulated points ``points`` (K, 3) gives the template's pose (Kabsch);
    that pose is projected into both images and scored against the detections ``pixels``
    (2, K, 2) by the truncated squared residual over each detection's σ (``sigma_px`` (2, K);
    MSAC: a landmark beyond ``sigmas`` costs the same however far). The best pose's landmarks
    within ``sigmas`` in both images are returned as the new ``use`` (K,). Why: a single wrong
    peak that passes the confidence gate (a landmark behind the boom, matched to a different
    part in the other image) triangulates metres off, and the least-squares fit then turns the
    template through it; a flipped start the refinement cannot leave. Fewer than four
    candidates, a consensus of fewer than three, or ``sigmas`` None: ``use`` as given."""
    use = np.asarray(use, dtype=bool) & np.isfinite(points).all(axis=1)
    candidates = np.flatnonzero(use)
    if sigmas is None or len(candidates) < 4:
        return use
    triples = np.array(list(itertools.combinations(range(len(candidates)), 3)))
    body = np.asarray(template_points, dtype=float)[candidates]
    rotation, translation = _kabsch_batch(body[triples], np.asarray(points)[candidates][triples])
    world = np.einsum("sij,mj->smi", rotation, body) + translation[:, None]  # (S, m, 3)
    tolerance = sigmas * np.asarray(sigma_px, dtype=float)[:, candidates]  # (2, m)
    inside = np.ones(world.shape[:2], dtype=bool)
    cost = np.zeros(len(world))
    for side, name in enumerate((LEFT, RIGHT)):
        camera = projection_matrix(rig, name)
        h = world @ camera[:, :3].T + camera[:, 3]
        in_front = h[..., 2] > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = h[..., :2] / h[..., 2:]
        distance = np.linalg.norm(uv - np.asarray(pixels, dtype=float)[side, candidates], axis=-1)
        distance = np.where(in_front & np.isfinite(distance), distance, np.inf)
        scaled = distance / tolerance[side]
        inside &= scaled <= 1.0
        cost += np.sum(np.minimum(scaled, 1.0) ** 2, axis=1)
    best = int(np.argmin(cost))
    if inside[best].sum() < 3:
        return use
    chosen = np.zeros_like(use)
    chosen[candidates[inside[best]]] = True
    return chosen


# The two-view refinement's robust loss: a landmark's image residual beyond this many of its
# own σ counts linearly, not squared (Huber), so one wrong peak cannot drag the pose.
HUBER_SIGMAS = 2.0
REFINE_ITERATIONS = 10


def _rotation_from_vector(vector: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(vector))
    if theta < 1e-12:
        return np.eye(3)
    k = _cross_matrix(vector / theta)
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * (k @ k)


# How far the refinement may move the position from the triangulated fit. It corrects that
# fit's depth error, metres at times: on the 813-pair model's 500 test pairs the largest move
# was 5.9 m, and the 12 moves beyond 3 m took those pairs' median error from 4.6 m to 0.45 m.
# Detections that disagree (an untrained network's, a wrecked image's) let it walk down the
# line of sight instead, to 10¹² m, shrinking the aircraft onto them.
MAX_DEPARTURE_M = 10.0


def _linearised(cameras, body, observed, weights, rotation, translation):
    """The template ``body`` (k, 3) at (R, t) against detections ``observed`` (2, k, 2) in the
    two ``cameras`` (3×4 each): whitened residuals (2·2k,) and their Jacobian (2·2k, 6) in
    (δt, ω), each image's rows over the detections' σ (``weights`` (2, k) = 1/σ)."""
    turned = body @ rotation.T  # R q
    world = turned + translation
    residuals, jacobians = [], []
    for side, camera in enumerate(cameras):
        h = world @ camera[:, :3].T + camera[:, 3]
        uv = h[:, :2] / h[:, 2:]
        # d(u, v)/dX = (P_row − (u, v)·P_2) / h_2; dX/d(δt, ω) = [I, −[Rq]ₓ].
        d_uv = (camera[None, :2, :3] - uv[:, :, None] * camera[None, 2:3, :3]) / h[:, 2:, None]
        d_pose = np.concatenate(
            [np.broadcast_to(np.eye(3), (len(body), 3, 3)), -_cross_matrix(turned)], axis=2
        )
        w = weights[side][:, None]
        # A landmark this image does not see (weight 0) adds zero rows, even where it lands
        # on the camera's plane.
        seen = w > 0
        residuals.append(np.where(seen, (uv - observed[side]) * w, 0.0).ravel())
        jacobians.append(np.where(seen[:, :, None], d_uv @ d_pose * w[:, :, None], 0.0)
                         .reshape(-1, 6))  # fmt: skip
    return np.concatenate(residuals), np.concatenate(jacobians)


def _robust_cost(residual: np.ndarray) -> float:
    """Huber cost of whitened (u, v) residual pairs, quadratic within ``HUBER_SIGMAS``."""
    norm = np.hypot(residual[0::2], residual[1::2])
    return float(np.sum(np.where(norm <= HUBER_SIGMAS, norm**2 / 2,
                                 HUBER_SIGMAS * (norm - HUBER_SIGMAS / 2))))  # fmt: skip


def _refinement_inputs(rig, template_points, pixels, sigma_px, use):
    """``use``: (K,) the landmarks seen in both images, or (2, K) per image (a landmark one
    image does not see weighs nothing there: its rows of the residual are zero)."""
    use = np.asarray(use, dtype=bool)
    per_image = np.broadcast_to(use, (2, len(use))) if use.ndim == 1 else use
    either = per_image.any(axis=0)
    body = np.asarray(template_points, dtype=float)[either]
    observed = np.asarray(pixels, dtype=float)[:, either]  # (2, k, 2)
    weights = 1.0 / np.maximum(np.asarray(sigma_px, dtype=float)[:, either], 1e-6)  # (2, k)
    weights = np.where(per_image[:, either], weights, 0.0)
    cameras = [projection_matrix(rig, side) for side in (LEFT, RIGHT)]
    return cameras, body, observed, weights


def whitened_residuals(rig: StereoRig, template_points, pixels, sigma_px, pose) -> np.ndarray:
    """(2, K) how far ``pose`` reprojects each landmark from its detection in each image, in
    the detection's own σ (``pose`` anything with ``position`` and ``rotation``)."""
    every = np.ones(len(template_points), dtype=bool)
    cameras, body, observed, weights = _refinement_inputs(rig, template_points, pixels, sigma_px,
                                                          every)  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        residual = _linearised(cameras, body, observed, weights, pose.rotation, pose.position)[0]
    norm = np.hypot(residual[0::2], residual[1::2]).reshape(2, -1)
    return np.where(np.isfinite(norm), norm, np.inf)


def level_start(template_points, points, covariances, use) -> PoseFit:
    """The template unturned (the attitude a receiver holds in the refuelling position, about
    which the sets' rotation noise is drawn), placed on the weighted centroid of the ``use``
    triangulated points: a start for ``refine_pose`` that no wrong turn of a rigid fit took.
    It carries no σ: only a refinement from it (which has one) is an answer."""
    body = np.asarray(template_points, dtype=float)[use]
    seen, cov = np.asarray(points, dtype=float)[use], np.asarray(covariances)[use]
    w = point_weights(cov)
    w = w / w.sum()
    translation = w @ seen - w @ body
    residual = float(np.sqrt(np.sum(w * np.sum((body + translation - seen) ** 2, axis=1))))
    return PoseFit(translation, np.eye(3), np.zeros((3, 3)), 0.0, residual, len(body))


def reprojection_cost(rig: StereoRig, template_points, pixels, sigma_px, use, pose: PoseFit):
    """The refinement's robust cost of ``pose``: how well it reprojects the ``use`` landmarks
    onto their detections in both images, each residual over its σ (lower is better)."""
    cameras, body, observed, weights = _refinement_inputs(rig, template_points, pixels, sigma_px,
                                                          use)  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        residual = _linearised(cameras, body, observed, weights, pose.rotation, pose.position)[0]
    cost = _robust_cost(residual)
    return cost if np.isfinite(cost) else np.inf


def refine_pose(rig: StereoRig, template_points, pixels, sigma_px, use, start: PoseFit) -> PoseFit:
    """The pose that best reprojects the template into both images: Gauss–Newton on every
    seen landmark's pixel residual in the left and the right image, each over its own σ,
    with a Huber loss (``HUBER_SIGMAS``), from the triangulated fit ``start``.

    Why: triangulation turns a pixel's error into a depth error the baseline magnifies
    (at 16 m, one pixel of disparity is about a metre), and the rigid fit of the triangulated
    points weighs each point by one isotropic figure, so that depth noise turns the template.
    In the images every residual is a pixel with its own σ; the fit there keeps the
    triangulation's depth noise out of the attitude. ``pixels`` (2, K, 2) and ``sigma_px``
    (2, K) are the left and right detections; ``use`` (K,) the landmarks seen in both, or
    (2, K) those each image sees (one image alone: ``keypoints.one_view``).
    σ: the Gauss–Newton covariance (JᵀWJ)⁻¹, scaled up by the a-posteriori variance
    factor where the residuals spread more than their σ allow."""
    cameras, body, observed, weights = _refinement_inputs(rig, template_points, pixels, sigma_px,
                                                          use)  # fmt: skip
    rotation, translation = start.rotation, start.position.copy()

    def linearised(rotation, translation):
        return _linearised(cameras, body, observed, weights, rotation, translation)

    start_cost = _robust_cost(linearised(rotation, translation)[0])
    for _ in range(REFINE_ITERATIONS):
        residual, jacobian = linearised(rotation, translation)
        norm = np.hypot(residual[0::2], residual[1::2])  # per landmark and image, in σ
        robust = np.repeat(HUBER_SIGMAS / np.maximum(norm, HUBER_SIGMAS), 2)
        scaled = np.sqrt(robust)
        step = -np.linalg.lstsq(jacobian * scaled[:, None], residual * scaled, rcond=None)[0]
        translation = translation + step[:3]
        rotation = _rotation_from_vector(step[3:]) @ rotation
        if np.linalg.norm(step[:3]) < 1e-5 and np.linalg.norm(step[3:]) < 1e-6:
            break
    residual, jacobian = linearised(rotation, translation)
    information = jacobian.T @ jacobian
    try:
        covariance = np.linalg.inv(information)
    except np.linalg.LinAlgError:
        return start
    moved = float(np.linalg.norm(translation - start.position))
    if not (np.isfinite(covariance).all() and np.isfinite(translation).all()
            and np.isfinite(residual).all() and np.all(np.diag(covariance) >= 0)
            and _robust_cost(residual) <= start_cost
            and moved <= MAX_DEPARTURE_M):  # fmt: skip
        # Landmarks behind a camera or all in a line (a wrecked image's detections), a step
        # that made the fit worse, or one that walked off along the line of sight: no
        # well-posed refinement, the triangulated fit stands.
        return start
    dof = 2 * int(np.count_nonzero(weights)) - 6
    factor = max(1.0, float(residual @ residual) / dof) if dof > 0 else 1.0
    covariance = covariance * factor
    rotation_sigma = float(np.degrees(np.sqrt(np.trace(covariance[3:, 3:]))))
    # residual_m stays the triangulated fit's: the refinement's residuals are pixels.
    return PoseFit(translation, rotation, covariance[:3, :3], rotation_sigma, start.residual_m,
                   start.used, factor)  # fmt: skip

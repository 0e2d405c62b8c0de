"""The classical baseline's parts, and SGBM + ICP on a stereo pair rendered here in numpy.

The synthetic pair is an exact pinhole render of the rig of docs/thesis.md §1 (ray-cast ellipsoids
with a 3-D value-noise texture fixed to the body, 2×2 supersampled; a background at infinity, the
same in both views), so the truth is known to the millimetre and the test measures only the
baseline.
"""

import copy
import functools
from dataclasses import replace

import numpy as np
import pytest

from stereo_lightning.classical.icp import (
    ICPParams,
    centroid_guess,
    icp,
    rigid_fit,
    translation_search,
    visible,
)
from stereo_lightning.classical.pipeline import (
    ClassicalEstimator,
    CloudParams,
    NoReceiverError,
    remove_outliers,
)
from stereo_lightning.classical.rig_correction import orientation_homography, scaled_rig
from stereo_lightning.classical.stereo import (
    SearchWindow,
    SGBMParams,
    disparity_map,
    num_disparities_for,
    point_cloud,
    window_around,
)
from stereo_lightning.studio import aircraft
from stereo_lightning.studio.aircraft import Part
from stereo_lightning.studio.camera import (
    LEFT,
    RIGHT,
    StereoRig,
    rotation_matrix,
)
from stereo_lightning.studio.model_cloud import (
    ModelCloud,
    load_cloud,
    receiver_cloud,
    sample_parts,
    save_cloud,
)
from stereo_lightning.studio.rig_error import RightCameraError

# A fuselage, a wing, one fin and one pod (centre, semi-axes; body frame): no mirror symmetry.
ELLIPSOIDS = (
    ((0.0, 0.0, 0.0), (3.5, 0.8, 0.8)),
    ((-0.5, 0.0, -0.3), (1.2, 5.0, 0.2)),
    ((2.6, 0.0, 0.9), (0.8, 0.12, 0.9)),
    ((-1.0, -2.2, -0.5), (1.1, 0.35, 0.35)),
)


def value_noise(points: np.ndarray, spacing: float, seed: int = 0) -> np.ndarray:
    """Smooth 3-D noise in [0, 1]: hashed lattice values, smoothstep-trilinear between them."""
    grid = points / spacing
    corner = np.floor(grid).astype(np.int64)
    f = grid - corner
    f = f * f * (3 - 2 * f)
    table = np.random.default_rng(seed).random(1 << 16)
    out = np.zeros(points.shape[:-1])
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                key = (
                    (corner[..., 0] + dx) * 73856093
                    ^ (corner[..., 1] + dy) * 19349663
                    ^ (corner[..., 2] + dz) * 83492791
                )
                weight = (
                    (f[..., 0] if dx else 1 - f[..., 0])
                    * (f[..., 1] if dy else 1 - f[..., 1])
                    * (f[..., 2] if dz else 1 - f[..., 2])
                )
                out += weight * table[key & 0xFFFF]
    return out


def render(rig: StereoRig, side: str, rotation, position, supersample: int = 2) -> np.ndarray:
    """A grey uint8 image of the ellipsoids at the pose, seen by one camera of the rig."""
    h, w, s = rig.height, rig.width, supersample
    cols, rows = np.meshgrid((np.arange(w * s) + 0.5) / s, (np.arange(h * s) + 0.5) / s)
    cx, cy = rig.principal_point
    rays = np.stack(
        [(cols - cx) / rig.focal_px, (rows - cy) / rig.focal_px, np.ones_like(cols)], -1
    )
    rays = rays @ rig.rotation(side).T @ rotation  # to the body frame
    origin = (rig.centre(side) - position) @ rotation
    nearest = np.full(rays.shape[:2], np.inf)
    for centre, semi in ELLIPSOIDS:
        o, d = (origin - centre) / semi, rays / semi  # the ellipsoid becomes the unit sphere
        a, b, c = np.sum(d * d, -1), 2 * np.sum(o * d, -1), np.sum(o * o) - 1
        disc = b * b - 4 * a * c
        t = np.where(disc >= 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        nearest = np.where((t > 0) & (t < nearest), t, nearest)
    hit = np.isfinite(nearest)
    background = np.random.default_rng(1).random((h * s, w * s))
    import cv2

    image = 0.3 + 2 * (cv2.GaussianBlur(background, (0, 0), 2 * s) - 0.5)
    image[hit] = 0.1 + 0.8 * value_noise(origin + rays[hit] * nearest[hit][:, None], 0.1)
    image = image.reshape(h, s, w, s).mean(axis=(1, 3))
    return np.clip(image * 255, 0, 255).astype(np.uint8)


def ellipsoid_cloud(count: int, seed: int = 0) -> ModelCloud:
    """Points uniform by area on the ellipsoids (rejection on the area element), normals."""
    rng = np.random.default_rng(seed)
    points, normals = [], []
    per = count // len(ELLIPSOIDS)
    semis = np.array([s for _, s in ELLIPSOIDS])
    # Knud Thomsen's area approximation, to share the points out by area.
    areas = 4 * np.pi * ((np.prod(semis, 1) ** 1.6 * np.sum(semis**-1.6, 1)) / 3) ** (1 / 1.6)
    for (centre, semi), n in zip(
        ELLIPSOIDS, rng.multinomial(count, areas / areas.sum()), strict=True
    ):
        a, b, c = semi
        kept = []
        while sum(len(k) for k in kept) < n:
            u = rng.normal(size=(4 * n + 16, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            element = np.sqrt(
                (b * c * u[:, 0]) ** 2 + (a * c * u[:, 1]) ** 2 + (a * b * u[:, 2]) ** 2
            )
            kept.append(u[rng.random(len(u)) < element / max(b * c, a * c, a * b)])
        u = np.concatenate(kept)[:n]
        normal = u / np.asarray(semi)
        points.append(u * semi + centre)
        normals.append(normal / np.linalg.norm(normal, axis=1, keepdims=True))
    del per
    return ModelCloud(np.concatenate(points), np.concatenate(normals))


RIG_640 = StereoRig(640, 360, 90.0, 2.0)


@pytest.fixture(scope="module")
def estimator_640():
    sgbm = SGBMParams(num_disparities=num_disparities_for(RIG_640, 8.0))
    return ClassicalEstimator(RIG_640, ellipsoid_cloud(30_000), sgbm, CloudParams(far_m=30.0))


# Measured over 8 random poses at 12–20 m with ±5° rotations (640×360, this renderer): the
# worst error was 4.7 cm, the RMSE 3.5 cm. One pixel of disparity is 22–63 cm of depth here,
# so that is sub-pixel stereo (≈0.1 px) averaged over ~2,000 points; 7 cm leaves room for
# platform differences in OpenCV while still failing a depth or lateral slip of one surface.
TOLERANCE_M = 0.07


@pytest.mark.parametrize(
    "position, rotation_deg",
    [((14.6, 2.3, -0.8), (3.0, -2.0, 4.0)), ((18.6, -0.7, 0.2), (-4.0, 4.0, -5.0))],
)
def test_sgbm_and_icp_recover_a_known_pose_from_a_rendered_pair(
    estimator_640, position, rotation_deg
):
    rotation, position = rotation_matrix(*rotation_deg), np.asarray(position)
    left = render(RIG_640, LEFT, rotation, position)
    right = render(RIG_640, RIGHT, rotation, position)
    estimate = estimator_640.estimate(left, right)
    assert np.linalg.norm(estimate.position - position) < TOLERANCE_M
    angle = np.degrees(
        np.arccos(np.clip((np.trace(estimate.rotation.T @ rotation) - 1) / 2, -1, 1))
    )
    assert angle < 2.0
    assert estimate.sensed_points > 500
    assert not (estimate.low_confidence or estimate.turned)
    assert set(estimate.timings_ms) == {"sgbm_ms", "cloud_ms", "icp_ms", "total_ms"}
    assert estimate.timings_ms["total_ms"] >= estimate.timings_ms["icp_ms"] > 0
    # Told that the receiver never turns more than a degree, the same fit is flagged for its
    # turn (not its cloud: the sparse rule tells the two apart).
    strict = copy.copy(estimator_640)
    strict.max_rotation_deg = 1.0
    flagged = strict.estimate(left, right)
    assert flagged.turned and flagged.low_confidence


def test_told_the_true_rig_sgbm_and_icp_undo_a_calibration_error(estimator_640):
    """A right camera turned 0.3° in yaw with a 3 % longer baseline: assuming the nominal rig
    the depth is biased by tens of centimetres; told the truth (rig_correction) the pipeline
    is as precise as on a perfect rig."""
    error = RightCameraError(roll_deg=0.2, pitch_deg=-0.15, yaw_deg=0.3, baseline_scale=1.03)
    true = RIG_640.with_error(error)
    rotation, position = rotation_matrix(2.0, -1.0, 3.0), np.array([14.6, 2.3, -0.8])
    left, right = render(true, LEFT, rotation, position), render(true, RIGHT, rotation, position)
    assumed = estimator_640.estimate(left, right)
    told = estimator_640.estimate(left, right, error)
    assert np.linalg.norm(assumed.position - position) > 0.3
    assert np.linalg.norm(told.position - position) < TOLERANCE_M


def test_the_orientation_homography_moves_each_pixel_to_the_nominal_cameras():
    error = RightCameraError(roll_deg=0.5, pitch_deg=-0.3, yaw_deg=0.4, baseline_scale=1.03)
    points = np.array([[15.0, 1.0, -0.5], [18.0, -2.0, 1.0], [30.0, 6.0, 3.0]])
    seen, _ = RIG_640.with_error(error).project(points, RIGHT)
    wanted, _ = scaled_rig(RIG_640, error).project(points, RIGHT)
    homography = orientation_homography(RIG_640, error)
    moved = np.c_[seen - 0.5, np.ones(len(seen))] @ homography.T  # OpenCV's pixel centres
    assert np.allclose(moved[:, :2] / moved[:, 2:] + 0.5, wanted, atol=1e-9)
    assert np.abs(seen - wanted).max() > 2.0  # the turn moves them by pixels


def test_disparity_of_a_rendered_pair_gives_the_true_depths():
    rig = StereoRig(320, 180, 90.0, 2.0)
    rotation, position = np.eye(3), np.array([12.0, 0.0, 0.0])
    left, right = render(rig, LEFT, rotation, position), render(rig, RIGHT, rotation, position)
    disparity = disparity_map(left, right, SGBMParams(num_disparities=48))
    points, pixels = point_cloud(disparity, rig, far_m=30.0)
    assert len(points) > 300
    # Every sensed point lies on an ellipsoid: its implicit value is ≈ 1 on one of them.
    body = points - position
    closest = np.min(
        [np.abs(np.linalg.norm((body - c) / s, axis=1) - 1) * min(s) for c, s in ELLIPSOIDS],
        axis=0,
    )
    assert np.median(closest) < 0.1  # one pixel of disparity is 45 cm at 12 m
    assert pixels.shape == (len(points), 2)


def test_rigid_fit_recovers_an_exact_transform():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(50, 3))
    rotation = rotation_matrix(10.0, -20.0, 30.0)
    target = source @ rotation.T + [1.0, 2.0, 3.0]
    found_rotation, found_translation = rigid_fit(source, target)
    np.testing.assert_allclose(found_rotation, rotation, atol=1e-9)
    np.testing.assert_allclose(found_translation, [1.0, 2.0, 3.0], atol=1e-9)


def test_trimmed_icp_ignores_outliers_and_converges_from_a_metre_off():
    model = receiver_cloud(20_000, seed=1)
    viewpoint = np.array([0.0, 1.0, 0.0])
    rotation, position = rotation_matrix(2.0, -3.0, 4.0), np.array([16.0, 1.0, -0.5])
    seen = visible(model, rotation, position, viewpoint)
    rng = np.random.default_rng(2)
    sensed = model.points[seen][rng.choice(seen.sum(), 1500, replace=False)] @ rotation.T + position
    outliers = position + rng.uniform(-8, 8, size=(150, 3))  # 10 % junk in the region
    result = icp(
        np.vstack([sensed, outliers]), model, position + np.array([0.8, -0.4, 0.3]), viewpoint
    )
    assert np.linalg.norm(result.translation - position) < 0.02
    assert result.kept == round(ICPParams().trim * 1650)


def test_centroid_guess_lands_within_a_metre_on_a_clean_partial_view():
    model = receiver_cloud(20_000, seed=1)
    viewpoint, position = np.array([0.0, 1.0, 0.0]), np.array([15.0, -2.0, 1.0])
    sensed = model.points[visible(model, np.eye(3), position, viewpoint)] + position
    assert np.linalg.norm(centroid_guess(sensed, model, viewpoint) - position) < 1.0


def test_translation_search_recovers_a_start_metres_short_and_aside():
    # The failure it exists for: stereo points crowd the textured front, so the centroid
    # guess lands metres too near (and a metre or more aside); ICP from there locks short.
    model = receiver_cloud(20_000, seed=1)
    viewpoint, position = np.array([0.0, 1.0, 0.0]), np.array([17.0, 0.5, -1.0])
    seen = visible(model, np.eye(3), position, viewpoint)
    front = seen & (model.points[:, 0] < 0)  # the nose half only: the textured surfaces
    sensed = model.points[front] + position
    guess = position + np.array([-3.0, 1.0, 0.0])
    _, best = translation_search(sensed, model, guess, viewpoint)[0]
    assert np.linalg.norm(best - position) < 0.5  # a start in the right basin…
    result = icp(sensed, model, best, viewpoint)
    assert np.linalg.norm(result.translation - position) < 0.05  # …that ICP then settles


def test_fixed_rotation_icp_keeps_the_attitude_and_finds_the_translation():
    model = receiver_cloud(20_000, seed=1)
    viewpoint, position = np.array([0.0, 1.0, 0.0]), np.array([16.0, -1.0, 0.5])
    sensed = model.points[visible(model, np.eye(3), position, viewpoint)] + position
    start = position + np.array([0.4, 0.3, -0.2])
    result = icp(sensed, model, start, viewpoint, ICPParams(fixed_rotation=True))
    np.testing.assert_array_equal(result.rotation, np.eye(3))
    assert np.linalg.norm(result.translation - position) < 0.02


def test_visibility_drops_model_points_behind_a_masked_occluder():
    rig = StereoRig(320, 180, 90.0, 2.0)
    model = receiver_cloud(20_000, seed=1)
    position = np.array([16.0, 0.0, 0.0])
    seen = visible(model, np.eye(3), position, rig.centre(LEFT), rig)
    left = np.zeros((rig.height, rig.width), dtype=bool)
    left[:, : rig.width // 2] = True  # the left half of the left image hidden
    right = np.zeros_like(left)
    masked = visible(model, np.eye(3), position, rig.centre(LEFT), rig, masks=(left, right))
    assert masked.sum() < seen.sum() and not np.any(masked & ~seen)
    pixels, _ = rig.project(model.points[masked] + position, LEFT)
    assert np.all(pixels[:, 0] >= rig.width // 2)
    everything = (np.ones_like(left), right)
    assert not visible(model, np.eye(3), position, rig.centre(LEFT), rig, masks=everything).any()


def test_visibility_keeps_the_near_side_and_drops_hidden_surfaces():
    model = sample_parts([Part("a", "box", (0, 0, 0), (1, 1, 1), (0.5,) * 3)], 6000)
    seen = visible(model, np.eye(3), np.array([10.0, 0.0, 0.0]), np.zeros(3))
    # Seen head-on from −X: only the −X face (normal (−1, 0, 0)) faces the camera.
    assert seen.any()
    np.testing.assert_allclose(model.normals[seen], [[-1.0, 0.0, 0.0]] * seen.sum(), atol=1e-9)


def test_receiver_cloud_covers_the_aircraft_and_round_trips(tmp_path):
    cloud = receiver_cloud(5000, seed=3)
    lo, hi = aircraft.bounding_box()
    assert np.all(cloud.points >= lo - 1e-6) and np.all(cloud.points <= hi + 1e-6)
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0)
    # Area-uniform: the wings (about a third of the area) hold about a third of the points.
    assert np.ptp(cloud.points, axis=0) == pytest.approx(hi - lo, abs=0.3)
    npy, ply = save_cloud(cloud, tmp_path)
    again = load_cloud(npy)
    np.testing.assert_allclose(again.points, cloud.points, atol=1e-5)
    header = ply.read_text().splitlines()[:10]
    assert "element vertex 5000" in header
    np.testing.assert_array_equal(receiver_cloud(5000, seed=3).points, cloud.points)


def test_outlier_removal_drops_isolated_points():
    rng = np.random.default_rng(0)
    surface = rng.uniform(-2, 2, size=(2000, 3)) * [1, 1, 0.05] + [15, 0, 0]
    junk = rng.uniform(-12, 12, size=(40, 3)) + np.array([15, 0, 0])
    kept = remove_outliers(np.vstack([surface, junk]), CloudParams())
    assert len(kept) >= 1900
    assert np.sum(np.abs(kept[:, 2]) > 1.0) <= 4


def test_an_empty_view_is_refused_with_a_clear_error():
    rig = StereoRig(160, 90, 90.0, 2.0)
    blank = np.full((90, 160), 128, dtype=np.uint8)
    estimator = ClassicalEstimator(rig, receiver_cloud(2000), SGBMParams(num_disparities=32))
    with pytest.raises(NoReceiverError, match="sensed points"):
        estimator.estimate(blank, blank)
    with pytest.raises(ValueError, match="160x90"):
        estimator.estimate(blank[:, :100], blank[:, :100])


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="multiple of 16"):
        SGBMParams(num_disparities=40)
    with pytest.raises(ValueError, match="odd"):
        SGBMParams(block_size=4)
    with pytest.raises(ValueError, match="trim"):
        ICPParams(trim=0.0)
    assert num_disparities_for(StereoRig(320, 180, 90.0, 2.0), 3.5) == 96  # 91.4 px at 3.5 m


def test_the_boom_mask_covers_the_boom_differently_in_each_view():
    from stereo_lightning.classical.boom import boom_mask
    from stereo_lightning.studio.boom import nozzle_tip

    rig = StereoRig(320, 180, 90.0, 2.0)
    left, right = boom_mask(rig, LEFT, dilate_px=0), boom_mask(rig, RIGHT, dilate_px=0)
    for mask, side in ((left, LEFT), (right, RIGHT)):
        assert 0.01 < mask.mean() < 0.4
        # Just short of the nozzle's tip, on its axis, is boom; the sky above is not.
        (u, v), _ = rig.project(nozzle_tip() - [0.1, 0.0, -0.03], side)
        assert mask[int(v), int(u)]
        assert not mask[:20].any()
    assert (left != right).mean() > 0.01  # the cameras see it from either side
    assert boom_mask(rig, LEFT, dilate_px=2).sum() > left.sum()


def test_a_match_that_lands_on_the_right_views_boom_is_flagged():
    from stereo_lightning.classical.boom import matches_in_mask

    disparity = np.full((4, 40), 10.0)
    disparity[0, :] = np.nan
    right_mask = np.zeros((4, 40), dtype=bool)
    right_mask[:, 5:8] = True
    hit = matches_in_mask(disparity, right_mask)
    assert hit[1:, 15:18].all() and hit[1:].sum() == 9  # left column c matches right c − 10
    assert not hit[0].any()  # no disparity, no match


def test_model_downsampling_keeps_both_faces_of_a_thin_wing():
    from stereo_lightning.classical.icp import downsample

    cloud = receiver_cloud(8000)
    coarse = downsample(cloud, 0.5)
    assert len(coarse.points) < len(cloud.points) / 2
    # The wing's upper and lower skins share voxels; the normal octant keeps them apart.
    assert (coarse.normals[:, 2] > 0.9).any() and (coarse.normals[:, 2] < -0.9).any()
    assert downsample(cloud, 0.0) is cloud


def test_a_learned_start_is_kept_only_when_its_fit_ends_with_the_smaller_residual(estimator_640):
    rotation, position = rotation_matrix(3.0, -2.0, 4.0), np.array([14.6, 2.3, -0.8])
    left = render(RIG_640, LEFT, rotation, position)
    right = render(RIG_640, RIGHT, rotation, position)
    alone = estimator_640.estimate(left, right)
    # A start metres off lands ICP in a worse minimum than its own search: the search's fit stays.
    astray_start = position + np.array([6.0, 5.0, 3.0])
    astray = estimator_640.estimate(left, right, start=(astray_start, np.eye(3)))
    assert astray.started_from == "search"
    np.testing.assert_allclose(astray.position, alone.position)
    # A start at the truth ends no worse than the search, and within the tolerance.
    near = estimator_640.estimate(left, right, start=(position, rotation))
    assert near.icp.rms_m <= alone.icp.rms_m + 1e-12
    assert np.linalg.norm(near.position - position) < TOLERANCE_M


def test_a_trusted_start_is_refined_alone_and_the_search_is_left_out(estimator_640, monkeypatch):
    """``search=False`` (the learned estimate did not flag itself): ICP from the start only,
    on at most ``refine_points`` sensed points, as accurate as the two-start fit here."""
    import stereo_lightning.classical.pipeline as pipeline

    rotation, position = rotation_matrix(3.0, -2.0, 4.0), np.array([14.6, 2.3, -0.8])
    left = render(RIG_640, LEFT, rotation, position)
    right = render(RIG_640, RIGHT, rotation, position)
    start = (position + np.array([0.4, -0.2, 0.1]), rotation_matrix(2.0, -1.0, 3.0))
    searched = estimator_640.estimate(left, right, start=start)
    searches = []
    real_search = pipeline.translation_search
    monkeypatch.setattr(pipeline, "translation_search",
                        lambda *a, **k: searches.append(1) or real_search(*a, **k))  # fmt: skip
    trusted = estimator_640.estimate(left, right, start=start, search=False)
    assert not searches and trusted.started_from == "learned"
    assert trusted.icp.kept <= round(estimator_640.icp_params.trim * estimator_640.refine_points)
    assert np.linalg.norm(trusted.position - position) < TOLERANCE_M
    assert abs(np.linalg.norm(trusted.position - searched.position)) < TOLERANCE_M
    assert trusted.sensed_points == searched.sensed_points  # the flag counts the whole cloud


def test_the_live_hybrid_finishes_a_learned_start_and_falls_back_where_icp_has_no_cloud(
    estimator_640,
):
    """inference.hybrid_pair: one pair, the batch hybrid's rule. A learned estimate 60 cm
    off is finished by ICP to centimetres; a pair with no receiver in range keeps the learned
    answer and its σ."""
    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor

    rotation, position = rotation_matrix(3.0, -2.0, 4.0), np.array([14.6, 2.3, -0.8])
    off = np.array([0.6, -0.3, 0.2])
    guess = {"position": position + off, "attitude_deg": np.array([2.0, -1.0, 3.0]),
             "sigma_m": np.array([0.5, 0.3, 0.3])}  # fmt: skip
    hybrid = HybridPairPredictor(lambda left, right: guess, estimator_640)
    found = hybrid(
        render(RIG_640, LEFT, rotation, position), render(RIG_640, RIGHT, rotation, position)
    )
    assert found["path"] in ("classical", "classical-from-learned")
    assert np.linalg.norm(found["position"] - position) < TOLERANCE_M
    assert (found["sigma_m"] >= 0.02).all() and (found["sigma_m"] < 0.2).all()
    timings = found["timings_ms"]
    assert timings["total_ms"] >= timings["fit_ms"] > 0 and timings["learned_ms"] >= 0
    assert timings["total_ms"] >= max(timings["learned_ms"], timings["sensing_ms"]) > 0

    far = np.array([500.0, 0.0, 0.0])  # beyond the cloud's 30 m: nothing sensed
    empty = hybrid(render(RIG_640, LEFT, rotation, far), render(RIG_640, RIGHT, rotation, far))
    assert empty["path"] == "learned"
    assert np.array_equal(empty["position"], guess["position"])
    assert np.array_equal(empty["sigma_m"], guess["sigma_m"])

    # Vouched for (low_confidence False) with a σ that cannot reach 70 cm: ICP only refines
    # from it, and its fit, beyond HOLD_SIGMAS of that σ, does not overrule it.
    sure = {**guess, "sigma_m": np.full(3, 0.02), "low_confidence": False}
    held = HybridPairPredictor(lambda left, right: sure, estimator_640)(
        render(RIG_640, LEFT, rotation, position), render(RIG_640, RIGHT, rotation, position)
    )
    assert held["path"] == "learned-over-icp"
    assert np.array_equal(held["position"], sure["position"])
    # The same answer beyond a trust bound on its σ is searched, and ICP's fit stands.
    bounded = HybridPairPredictor(lambda left, right: sure, estimator_640, trust_sigma_m=0.01)(
        render(RIG_640, LEFT, rotation, position), render(RIG_640, RIGHT, rotation, position)
    )
    assert bounded["path"] in ("classical", "classical-from-learned")
    assert np.linalg.norm(bounded["position"] - position) < TOLERANCE_M


# The receiver the 640 × 360 window tests share, and its pair (rendered once).
POSE_640 = (rotation_matrix(3.0, -2.0, 4.0), np.array([14.6, 2.3, -0.8]))


@functools.cache
def _rendered_640() -> tuple[np.ndarray, np.ndarray]:
    rotation, position = POSE_640
    return render(RIG_640, LEFT, rotation, position), render(RIG_640, RIGHT, rotation, position)


def pair_640() -> tuple[np.ndarray, np.ndarray]:
    return tuple(image.copy() for image in _rendered_640())  # a test may draw on its copy


def sgbm_640() -> SGBMParams:
    return SGBMParams(num_disparities=num_disparities_for(RIG_640, 8.0))


def test_a_search_window_matches_as_the_whole_image_does_inside_it_and_nothing_outside():
    """SGBM on the window's crop gives the whole image's disparities there (the crop reaches
    as far left as the disparities it searches), and leaves the rest unmatched."""
    (rotation, position), (left, right), sgbm = POSE_640, pair_640(), sgbm_640()
    cloud = ellipsoid_cloud(5_000)
    world = cloud.points @ rotation.T + position
    window = window_around(RIG_640, world, margin_m=0.5, block_size=sgbm.block_size)
    (r0, r1), (c0, c1) = window.rows, window.cols
    pixels, depth = RIG_640.project(world, LEFT)
    assert (pixels[:, 0] >= c0).all() and (pixels[:, 0] <= c1).all()
    assert (pixels[:, 1] >= r0).all() and (pixels[:, 1] <= r1).all()
    assert window.num_disparities >= RIG_640.disparity(depth.min() - 0.5)
    assert window.num_disparities < sgbm.num_disparities  # fewer than the whole range
    assert (r1 - r0) * (c1 - c0) < 0.5 * RIG_640.width * RIG_640.height

    whole = disparity_map(left, right, sgbm)
    windowed = disparity_map(left, right, sgbm, window)
    inside = np.zeros(whole.shape, dtype=bool)
    inside[r0:r1, c0:c1] = True
    assert np.isnan(windowed[~inside]).all()
    both = inside & np.isfinite(whole) & np.isfinite(windowed)
    assert both.sum() > 0.95 * (inside & np.isfinite(whole)).sum()
    assert np.median(np.abs(whole[both] - windowed[both])) == 0.0
    assert np.mean(np.abs(whole[both] - windowed[both]) > 1.0) < 0.02


def test_a_windows_cloud_is_made_of_its_box_alone_with_the_whole_images_points():
    """The masks and the cloud of a window's disparities come from its box (grown by the
    texture filter's reach), point for point what the whole image's masks give; the boom
    mask and the box's origin included."""
    from stereo_lightning.classical.stereo import untextured_mask

    (rotation, position), (left, right), sgbm = POSE_640, pair_640(), sgbm_640()
    estimator = ClassicalEstimator(RIG_640, ellipsoid_cloud(5_000), sgbm,
                                   CloudParams(far_m=30.0), boom_dilate_px=2)  # fmt: skip
    world = estimator.model.points @ rotation.T + position
    window = window_around(RIG_640, world, margin_m=0.5, block_size=sgbm.block_size)
    disparity = disparity_map(left, right, sgbm, window)
    boxed = estimator.sensed_cloud(disparity, left, max_points=800, window=window)
    whole = estimator.sensed_cloud(disparity, left, max_points=800)
    assert len(boxed) > 300 and np.array_equal(boxed, whole)
    box = ((5, 40), (RIG_640.width - 30, RIG_640.width))  # reaches the image's right edge
    full = untextured_mask(left, 5, 2.0)
    assert np.array_equal(untextured_mask(left, 5, 2.0, box), full[5:40, -30:])


def test_a_window_within_a_budget_skips_rows_and_its_fit_stays_accurate():
    """Disparity runs along rows: every other row keeps each match's precision, and the
    trusted fit on that cloud is as accurate. A grey window matches OpenCV's grey image."""
    (rotation, position), (left, right), sgbm = POSE_640, pair_640(), sgbm_640()
    model = ellipsoid_cloud(30_000)
    world = model.points @ rotation.T + position
    window = window_around(RIG_640, world, margin_m=1.0, block_size=sgbm.block_size)
    half = window.within(replace(window, row_step=2).cells)
    assert half.row_step == 2 and window.within(half.cells - 1).row_step == 3
    assert window.within(10 * window.cells).row_step == 1
    skipped = disparity_map(left, right, sgbm, half)
    (r0, r1), _ = half.rows, half.cols
    kept_rows = np.zeros(len(skipped), dtype=bool)
    kept_rows[r0:r1:2] = True
    assert np.isnan(skipped[~kept_rows]).all() and np.isfinite(skipped[kept_rows]).any()

    windowed = ClassicalEstimator(RIG_640, model, sgbm, CloudParams(far_m=30.0),
                                  window_margin_m=1.0)  # fmt: skip
    windowed.window_max_cells = window.cells // 3
    start = (position + np.array([0.4, -0.2, 0.1]), rotation_matrix(2.0, -1.0, 3.0))
    assert windowed.search_window(start).row_step >= 3
    estimate = windowed.estimate(left, right, start=start, search=False)
    assert np.linalg.norm(estimate.position - position) < TOLERANCE_M

    grey = disparity_map(left, right, sgbm, window)
    colour = [np.dstack([image] * 3) for image in (left, right)]
    assert np.array_equal(disparity_map(*colour, sgbm, replace(window, grey=True)), grey,
                          equal_nan=True)  # fmt: skip
    with pytest.raises(ValueError, match="row_step"):
        replace(window, row_step=0)
    with pytest.raises(ValueError, match="max_cells"):
        window.within(0)


def test_a_windowed_trusted_start_is_as_accurate_and_the_live_hybrid_senses_after_it():
    (_, position), (left, right), sgbm = POSE_640, pair_640(), sgbm_640()
    windowed = ClassicalEstimator(
        RIG_640, ellipsoid_cloud(30_000), sgbm, CloudParams(far_m=30.0), window_margin_m=1.0
    )
    start = (position + np.array([0.4, -0.2, 0.1]), rotation_matrix(2.0, -1.0, 3.0))
    assert windowed.search_window(start) is not None
    estimate = windowed.estimate(left, right, start=start, search=False)
    assert np.linalg.norm(estimate.position - position) < TOLERANCE_M
    # An untrusted start is searched for in a window grown by untrusted_margin_factor.
    trusted, untrusted = windowed.search_window(start), windowed.search_window(start, False)
    assert untrusted.rows[0] < trusted.rows[0] and untrusted.cols[1] > trusted.cols[1]
    assert untrusted.num_disparities >= trusted.num_disparities
    searched = windowed.estimate(left, right, start=start)
    assert searched.started_from in ("search", "learned")
    assert np.linalg.norm(searched.position - position) < TOLERANCE_M

    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor

    answer = {"position": start[0], "attitude_deg": np.array([2.0, -1.0, 3.0]),
              "sigma_m": np.full(3, 0.2), "low_confidence": False}  # fmt: skip
    found = HybridPairPredictor(lambda left, right: answer, windowed)(left, right)
    assert found["path"] == "classical-from-learned"
    assert np.linalg.norm(found["position"] - position) < TOLERANCE_M
    timings = found["timings_ms"]
    assert timings["total_ms"] >= timings["learned_ms"] + timings["sensing_ms"]


def test_a_trackers_prior_senses_beside_the_network_where_its_window_holds_the_start():
    """With a prior the window is sensed before the learned answer; its cloud serves where
    the learned start's window lies inside it, and is sensed again where it does not."""
    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor

    (rotation, position), (left, right), sgbm = POSE_640, pair_640(), sgbm_640()
    windowed = ClassicalEstimator(RIG_640, ellipsoid_cloud(30_000), sgbm, CloudParams(far_m=30.0),
                                  window_margin_m=1.0)  # fmt: skip
    start = position + np.array([0.1, -0.1, 0.05])
    answer = {"position": start, "attitude_deg": np.array([3.0, -2.0, 4.0]),
              "sigma_m": np.full(3, 0.1), "low_confidence": False}  # fmt: skip
    hybrid = HybridPairPredictor(lambda left, right: dict(answer), windowed)
    near = hybrid(left, right, prior=(position, rotation, 1.5))
    assert near["sensed_ahead"] and near["path"] == "classical-from-learned"
    assert np.linalg.norm(near["position"] - position) < TOLERANCE_M
    far = hybrid(left, right, prior=(position + np.array([0.0, 3.0, 0.0]), rotation, 1.0))
    assert not far["sensed_ahead"] and far["path"] == "classical-from-learned"
    assert np.linalg.norm(far["position"] - position) < TOLERANCE_M


def test_the_live_hybrid_searches_an_untrusted_start_only_where_its_refined_fit_flags_itself(
    monkeypatch,
):
    """``search_when_flagged``: an untrusted start near the receiver is refined, with no
    translation search, on a cloud capped at ``window_points``, and lands where the batch
    hybrid's searched fit does; where the refined fit flags itself, the search follows."""
    import stereo_lightning.classical.pipeline as pipeline
    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor

    (_, position), (left, right), sgbm = POSE_640, pair_640(), sgbm_640()
    windowed = ClassicalEstimator(RIG_640, ellipsoid_cloud(30_000), sgbm, CloudParams(far_m=30.0),
                                  window_margin_m=1.0)  # fmt: skip
    searches, capped = [], []
    real_search, real_sense = pipeline.translation_search, windowed.sense
    monkeypatch.setattr(pipeline, "translation_search",
                        lambda *a, **k: searches.append(1) or real_search(*a, **k))  # fmt: skip
    monkeypatch.setattr(windowed, "sense",
                        lambda *a, **k: capped.append(a[4] if len(a) > 4 else k.get("max_points"))
                        or real_sense(*a, **k))  # fmt: skip
    near = {"position": position + np.array([0.4, -0.2, 0.1]),
            "attitude_deg": np.array([2.0, -1.0, 3.0]), "sigma_m": np.full(3, 0.5)}  # fmt: skip
    batch = HybridPairPredictor(lambda left, right: near, windowed)(left, right)
    assert searches and capped == [None]
    searches.clear(), capped.clear()
    live = HybridPairPredictor(lambda left, right: near, windowed, search_when_flagged=True)
    found = live(left, right)
    assert not searches and capped == [windowed.window_points]
    assert found["path"] == "classical-from-learned"
    assert batch["path"] in ("classical", "classical-from-learned")
    assert np.linalg.norm(found["position"] - position) < TOLERANCE_M
    assert np.linalg.norm(found["position"] - batch["position"]) < TOLERANCE_M

    refined = []
    real_fit = windowed.fit
    monkeypatch.setattr(windowed, "fit", lambda *a, **k: refined.append(k["search"])
                        or replace(real_fit(*a, **k), low_confidence=not k["search"]))  # fmt: skip
    flagged = live(left, right)
    assert refined == [False, True] and searches  # refined, flagged, then searched
    assert np.linalg.norm(flagged["position"] - position) < TOLERANCE_M


def test_one_blas_thread_holds_inside_and_is_restored_after():
    from threadpoolctl import threadpool_info

    from stereo_lightning.machine.blas_threads import one_blas_thread

    def blas_threads():
        return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info()
                if lib["user_api"] == "blas"}  # fmt: skip

    before = blas_threads()
    assert before, "numpy's BLAS is not visible to threadpoolctl"
    with one_blas_thread():
        assert set(blas_threads().values()) == {1}
    assert blas_threads() == before


def test_a_negative_window_margin_is_refused():
    with pytest.raises(ValueError, match="window margin"):
        ClassicalEstimator(RIG_640, ellipsoid_cloud(1_000), window_margin_m=-0.1)
    with pytest.raises(ValueError, match="empty search window"):
        SearchWindow((10, 10), (0, 5), 16)


def test_the_live_hybrid_takes_a_fitted_bias_off_icps_answers_only(estimator_640):
    from stereo_lightning.classical.bias import AxisBias
    from stereo_lightning.inference.hybrid_pair import HybridPairPredictor

    rotation, position = rotation_matrix(3.0, -2.0, 4.0), np.array([14.6, 2.3, -0.8])
    guess = {"position": position + np.array([0.3, -0.2, 0.1]),
             "attitude_deg": np.array([2.0, -1.0, 3.0]), "sigma_m": np.full(3, 0.3)}  # fmt: skip
    bias = AxisBias(slope=(0.0, 0.01, 0.0), offset_m=(0.1, 0.0, 0.0), pairs=100)
    plain = HybridPairPredictor(lambda left, right: guess, estimator_640)
    corrected = HybridPairPredictor(lambda left, right: guess, estimator_640, bias=bias)
    pair = [render(RIG_640, side, rotation, position) for side in (LEFT, RIGHT)]
    found, fixed = plain(*pair), corrected(*pair)
    assert fixed["path"] == found["path"] != "learned"
    np.testing.assert_allclose(fixed["position"], bias.correct(found["position"]))
    assert abs(fixed["position"][0] - (found["position"][0] - 0.1)) < 1e-9
    far = np.array([500.0, 0.0, 0.0])  # nothing sensed: the learned answer, left as it is
    empty = corrected(*[render(RIG_640, side, rotation, far) for side in (LEFT, RIGHT)])
    assert empty["path"] == "learned"
    np.testing.assert_array_equal(empty["position"], guess["position"])

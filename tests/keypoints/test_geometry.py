"""Key points → pose: landmarks, projection, triangulation, rigid fit and σ (numpy only)."""

import numpy as np
import pytest

from stereo_lightning.keypoints.geometry import (
    PoseFit,
    _kabsch,
    _rotation_vector,
    consensus,
    fit_pose,
    level_start,
    pose_jacobian,
    project_landmarks,
    refine_pose,
    reprojection_cost,
    triangulate,
    variance_factor,
    world_points,
)
from stereo_lightning.keypoints.landmarks import MIN_LANDMARKS, template
from stereo_lightning.rotations import euler_to_matrix, geodesic_deg
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.rig_error import RightCameraError

RIG = StereoRig(hfov_deg=70.0, width=320, height=180, baseline_m=2.0)
POSE = (np.array([16.0, 0.3, -0.8]), np.array([3.0, -2.0, 4.0]))


@pytest.mark.parametrize("family", ["a10", "fighter", "transport"])
def test_every_family_has_enough_landmarks_spread_in_three_dimensions(family):
    names, points = template(family)
    assert len(names) >= MIN_LANDMARKS and len(set(names)) == len(names)
    assert "left_tailplane_tip" in names and "right_wingtip" in names
    spread = np.linalg.svd(points - points.mean(0), compute_uv=False)
    assert spread[-1] > 1.0  # not flat: the fit pins all three angles


@pytest.mark.parametrize("rig_error", [None, RightCameraError(0.5, 0.3, -0.3, 1.02)])
def test_exact_pixels_give_the_exact_pose_through_the_rig_they_were_seen_with(rig_error):
    rig = RIG if rig_error is None else RIG.with_error(rig_error)
    _, body = template("a10")
    labels = project_landmarks(rig, *POSE, body)
    assert labels.inside.all() and (labels.depth > 0).all()
    points, _ = triangulate(rig, labels.pixels[0], labels.pixels[1])
    np.testing.assert_allclose(points, world_points(*POSE, body), atol=1e-6)
    pose = fit_pose(body, points)
    np.testing.assert_allclose(pose.position, POSE[0], atol=1e-6)
    assert geodesic_deg(pose.rotation, euler_to_matrix(POSE[1])) < 1e-6
    if rig_error is not None:  # the nominal rig misreads a drifted pair by centimetres or more
        nominal, _ = triangulate(RIG, labels.pixels[0], labels.pixels[1])
        assert np.linalg.norm(fit_pose(body, nominal).position - POSE[0]) > 0.05


def test_sigma_carried_from_pixels_matches_the_spread_of_noisy_fits():
    _, body = template("a10")
    labels = project_landmarks(RIG, *POSE, body)
    sigma_px = 0.5
    rng = np.random.default_rng(0)
    positions, predicted = [], None
    for _ in range(300):
        noisy = labels.pixels + rng.normal(0, sigma_px, labels.pixels.shape)
        points, covariances = triangulate(RIG, noisy[0], noisy[1], np.full(len(body), sigma_px))
        pose = fit_pose(body, points, covariances)
        positions.append(pose.position)
        predicted = pose.sigma_m
    empirical = np.std(positions, axis=0)
    # First-order σ against 300 noisy fits: within 25 % on every axis.
    np.testing.assert_allclose(predicted, empirical, rtol=0.25)
    assert predicted[0] > predicted[1]  # depth is the least certain axis


@pytest.mark.parametrize(("noise_m", "tolerance"), [(0.0, 1e-6), (0.03, 0.03)])
def test_the_fits_closed_form_jacobian_is_its_central_difference(noise_m, tolerance):
    # Exact where the template fits (no residual); within a few per cent of the largest
    # entry at the centimetres of residual real landmarks leave.
    _, body = template("a10")
    rng = np.random.default_rng(1)
    points = world_points(*POSE, body) + rng.normal(0, noise_m, body.shape)
    weights = rng.uniform(0.5, 2.0, len(body))
    rotation, _ = _kabsch(body, points, weights)
    step, numeric = 1e-5, np.empty((6, points.size))
    for index in range(points.size):
        shift = np.zeros(points.size)
        shift[index] = step
        ends = []
        for sign in (1.0, -1.0):
            r, t = _kabsch(body, points + sign * shift.reshape(points.shape), weights)
            ends.append(np.concatenate([t, _rotation_vector(r @ rotation.T)]))
        numeric[:, index] = (ends[0] - ends[1]) / (2 * step)
    found = pose_jacobian(body, rotation, weights)
    assert np.abs(found - numeric).max() <= tolerance * np.abs(numeric).max()


def test_undetected_landmarks_are_left_out_and_too_few_are_refused():
    _, body = template("transport")
    labels = project_landmarks(RIG, *POSE, body)
    points, _ = triangulate(RIG, labels.pixels[0], labels.pixels[1])
    points[:4] = np.nan  # not found
    pose = fit_pose(body, points)
    assert pose.used == len(body) - 4
    np.testing.assert_allclose(pose.position, POSE[0], atol=1e-6)
    with pytest.raises(ValueError, match="3 landmarks or more"):
        fit_pose(body, points, use=np.arange(len(body)) < 6)


def test_a_datasets_labels_land_where_its_rig_projects_each_landmark(tmp_path):
    from stereo_lightning.keypoints.labels import dataset_landmarks
    from stereo_lightning.testing import write_fake_dataset

    root = write_fake_dataset(tmp_path / "pairs", name="pairs", attitude_noise_deg=5.0)
    found = dataset_landmarks(root, split="train")
    assert found.pixels.shape[1:] == (2, len(template("a10")[0]), 2) and found.valid.all()
    from stereo_lightning.dataset import Dataset

    labels = Dataset(root).manifest(split="train").to_pylist()[0]
    rig = Dataset(root).true_rig(labels["sequence_id"])
    exact = project_landmarks(
        rig, [labels[a] for a in "xyz"], [labels[a] for a in ("roll", "pitch", "yaw")],
        template("a10")[1],
    )  # fmt: skip
    np.testing.assert_allclose(found.pixels[0], exact.pixels)
    # Left and right agree in v (a rectified rig) and differ by the disparity f·B/Z in u.
    np.testing.assert_allclose(found.pixels[:, 0, :, 1], found.pixels[:, 1, :, 1], atol=1e-9)
    assert (found.pixels[:, 0, :, 0] > found.pixels[:, 1, :, 0]).all()


def test_a_depth_pass_marks_the_landmarks_something_nearer_covers(tmp_path):
    """Where a set has depth EXRs, a landmark is hidden in an image where the depth at its
    pixel is nearer than it by more than the margin; without them there is no such mark."""
    import OpenEXR
    import pyarrow as pa

    from stereo_lightning.dataset.manifest import read_manifest
    from stereo_lightning.keypoints.labels import dataset_landmarks
    from stereo_lightning.testing import write_fake_dataset, write_manifest

    root = write_fake_dataset(tmp_path / "pairs", name="pairs", size=(320, 180))
    assert dataset_landmarks(root).hidden is None
    table = read_manifest(root)
    far = np.full((180, 320), 1000.0, dtype=np.float32)
    wall = far.copy()
    wall[:, :160] = 2.0  # something 2 m from the left camera over the image's left half
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for name, depth in (("left.exr", wall), ("right.exr", far)):
        OpenEXR.File(header, {"Z": depth}).write(str(root / name))
    for column, name in (("left_depth_path", "left.exr"), ("right_depth_path", "right.exr")):
        index = table.schema.get_field_index(column)
        table = table.set_column(index, column, pa.array([name] * table.num_rows, pa.string()))
    write_manifest(root, table)
    found = dataset_landmarks(root)
    left_half = found.visible[:, 0] & (found.pixels[:, 0, :, 0] < 160)
    assert left_half.any() and (found.visible[:, 0] & ~left_half).any()
    np.testing.assert_array_equal(found.hidden[:, 0], left_half)
    assert not found.hidden[:, 1].any()


def test_a_landmark_that_does_not_fit_the_template_widens_the_sigma():
    """A wrong peak is as sharp as a right one: the fit's residual, not the heat maps' spread,
    is what says the pose is doubtful (the a-posteriori variance factor)."""
    _, body = template("a10")
    labels = project_landmarks(RIG, *POSE, body)
    sigma = np.full(len(body), 0.5)
    clean = fit_pose(body, *triangulate(RIG, labels.pixels[0], labels.pixels[1], sigma))
    wrong = labels.pixels.copy()
    wrong[0, 3] += [25.0, 0.0]  # one landmark's left peak on the wrong part of the aircraft
    doubtful = fit_pose(body, *triangulate(RIG, wrong[0], wrong[1], sigma))
    assert np.all(doubtful.sigma_m > 3 * clean.sigma_m)
    assert variance_factor(np.zeros((4, 3)), np.zeros((4, 3, 3)), np.ones(4)) == 1.0


@pytest.mark.parametrize("shift_px", [20.0, 60.0])
def test_a_wrong_peak_in_one_image_is_left_out_of_the_fit_by_the_consensus(shift_px):
    """A landmark matched to the wrong place in the right image (behind the boom, on another
    part) triangulates metres off. Every triple's pose votes; the best leaves that landmark
    out and keeps the rest, and the fit without it lands within centimetres, where the fit
    through it is ten or more off even after the robust refinement."""
    from stereo_lightning.keypoints.estimator import KeypointGeometry

    _, body = template("a10")
    labels = project_landmarks(RIG, *POSE, body)
    pixels = labels.pixels + np.random.default_rng(0).normal(0, 0.5, labels.pixels.shape)
    pixels[1, 3, 0] -= shift_px
    sigma = np.full((2, len(body)), 2.0)
    points, _ = triangulate(RIG, pixels[0], pixels[1], sigma.T)
    kept = consensus(RIG, body, points, pixels, sigma, np.ones(len(body), dtype=bool))
    np.testing.assert_array_equal(kept, np.arange(len(body)) != 3)
    confidence = np.ones((1, 2, len(body)))
    errors = {}
    for sigmas in (None, 3.0):
        geometry = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4, consensus_sigmas=sigmas)
        found = geometry.fit_detections(pixels[None], confidence, sigma[None])
        errors[sigmas] = np.linalg.norm(found["position"][0] - POSE[0])
    assert errors[3.0] < 0.03 < 0.05 < errors[None]


def test_the_consensus_keeps_exact_detections_and_leaves_too_few_to_vote_alone():
    _, body = template("a10")
    labels = project_landmarks(RIG, *POSE, body)
    sigma = np.full((2, len(body)), 1.0)
    points, _ = triangulate(RIG, labels.pixels[0], labels.pixels[1])
    every = np.ones(len(body), dtype=bool)
    np.testing.assert_array_equal(consensus(RIG, body, points, labels.pixels, sigma, every), every)
    three = np.arange(len(body)) < 3
    wrong = labels.pixels.copy()
    wrong[1, 0, 0] -= 50.0  # three landmarks cannot outvote one of them: left as given
    np.testing.assert_array_equal(consensus(RIG, body, points, wrong, sigma, three), three)
    assert consensus(RIG, body, points, wrong, sigma, every, sigmas=None).all()


def test_a_fit_turned_into_the_wrong_basin_is_tried_again_from_the_unturned_start(monkeypatch):
    """A rigid fit flipped by wrong depths is a basin the refinement cannot leave: from it the
    template stays turned and metres off. From the unturned start the same landmarks give the
    pose, at a far lower reprojection cost, and the estimator answers with that one."""
    from stereo_lightning.keypoints import estimator

    _, body = template("a10")
    body = np.asarray(body, dtype=float)
    labels = project_landmarks(RIG, *POSE, body)
    pixels = labels.pixels + np.random.default_rng(0).normal(0, 0.3, labels.pixels.shape)
    sigma, use = np.full((2, len(body)), 1.0), np.ones(len(body), dtype=bool)
    points, covariances = triangulate(RIG, pixels[0], pixels[1], sigma.T)
    good = fit_pose(body, points, covariances)
    turned = euler_to_matrix(np.array([180.0, 0.0, 30.0]))
    flipped = PoseFit(good.position + np.array([3.0, 0.0, 0.0]), turned,
                      good.position_covariance, 0.0, 0.0, len(body))  # fmt: skip
    stuck = refine_pose(RIG, body, pixels, sigma, use, flipped)
    assert np.linalg.norm(stuck.position - POSE[0]) > 2.0
    level = refine_pose(RIG, body, pixels, sigma, use, level_start(body, points, covariances, use))
    assert np.linalg.norm(level.position - POSE[0]) < 0.05
    costs = [reprojection_cost(RIG, body, pixels, sigma, use, fit) for fit in (stuck, level)]
    assert costs[1] < 0.01 * costs[0]

    monkeypatch.setattr(estimator, "fit_pose", lambda *args, **kwargs: flipped)
    for limit, recovered in ((5.0, True), (None, False)):  # no limit: nothing is tried again
        geometry = estimator.KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4,
                                              max_attitude_deg=limit)  # fmt: skip
        found = geometry.fit_detections(pixels[None], np.ones((1, 2, len(body))), sigma[None])
        error = np.linalg.norm(found["position"][0] - POSE[0])
        assert bool(error < 0.05) is recovered and not found["low_confidence"][0]


def perfect_heat_maps(rig, position, attitude_deg, body, stride=4):
    """What a perfect network gives for one pose: every landmark's peak and offset."""
    import torch

    from stereo_lightning.keypoints.heatmaps import heatmap_targets

    grid = (rig.height // stride, rig.width // stride)
    labels = project_landmarks(rig, np.asarray(position), np.asarray(attitude_deg), body)
    pixels = torch.as_tensor(labels.pixels, dtype=torch.float64)
    heat, offsets, _, _ = heatmap_targets(pixels, torch.as_tensor(labels.inside), grid, stride)
    logits = torch.logit(heat.float().clamp(1e-4, 1 - 1e-4))
    offset_maps = offsets.float()[..., None, None].expand(*offsets.shape, *grid)
    return logits, offset_maps.reshape(2, -1, *grid)


def test_a_fit_turned_beyond_the_datasets_rotation_noise_flags_itself():
    """The rule SGBM + ICP flags itself by: on the 813-pair model's test pairs it caught every
    error above 2 m. Within the noise the fit stands; beyond it, or with no fit, it is flagged;
    with no limit only a missing fit is."""
    import torch

    from stereo_lightning.keypoints.estimator import FLAGGED_SIGMA_FACTOR, KeypointGeometry

    _, body = template("a10")
    body = np.asarray(body, dtype=float)
    limited = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4, max_attitude_deg=5.0)
    free = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), 4)
    for attitude, flagged in (((3.0, -2.0, 4.0), False), ((2.0, 9.0, -1.0), True)):
        heat, offsets = perfect_heat_maps(RIG, POSE[0], attitude, body)
        found = limited.poses(heat, offsets)
        assert np.abs(found["position"][0] - POSE[0]).max() < 0.05
        assert bool(found["low_confidence"][0]) is flagged, attitude
        unlimited = free.poses(heat, offsets)
        assert not unlimited["low_confidence"][0]
        widened = found["sigma"][0] / unlimited["sigma"][0]
        np.testing.assert_allclose(widened, FLAGGED_SIGMA_FACTOR if flagged else 1.0)
    heat, offsets = perfect_heat_maps(RIG, POSE[0], POSE[1], body)
    nothing = free.poses(torch.full_like(heat, -20.0), offsets)  # no peak anywhere
    assert nothing["low_confidence"][0] and nothing["used"][0] == 0


def test_poses_triangulate_each_pair_through_the_rig_it_is_given():
    """KeypointGeometry.poses with one rig per pair (a drifted right camera's true rig) finds
    the pose exactly; through the nominal rig the same heat maps are centimetres off."""
    import torch

    from stereo_lightning.keypoints.estimator import KeypointGeometry
    from stereo_lightning.keypoints.heatmaps import heatmap_targets

    drifted = RIG.with_error(RightCameraError(0.5, 0.3, -0.3, 1.02))
    _, body = template("a10")
    labels = project_landmarks(drifted, *POSE, body)
    stride, grid = 4, (RIG.height // 4, RIG.width // 4)
    pixels = torch.as_tensor(labels.pixels, dtype=torch.float64)
    heat, offsets, _, _ = heatmap_targets(pixels, torch.as_tensor(labels.inside), grid, stride)
    logits = torch.logit(heat.float().clamp(1e-4, 1 - 1e-4))
    offset_maps = offsets.float()[..., None, None].expand(*offsets.shape, *grid)
    offset_maps = offset_maps.reshape(2, -1, *grid)
    geometry = KeypointGeometry(RIG, "a10", (RIG.width, RIG.height), stride)
    told = geometry.poses(logits, offset_maps, rigs=[drifted])
    assumed = geometry.poses(logits, offset_maps)
    assert np.linalg.norm(told["position"][0] - POSE[0]) < 0.01
    assert np.linalg.norm(assumed["position"][0] - POSE[0]) > 0.05


def test_the_two_view_refinement_beats_the_triangulated_fit_and_carries_its_sigma():
    """Pixel noise becomes depth noise in triangulation, which turns the rigid fit; fitting
    the template's reprojection in both images does not. Exact pixels give the exact pose;
    over 300 noisy draws the refined attitude error is well below the triangulated fit's, its
    position error no larger, and its σ matches the spread of its positions."""
    _, body = template("a10")
    labels = project_landmarks(RIG, *POSE, body)
    seen = np.ones(len(body), dtype=bool)
    sigma = np.full((2, len(body)), 0.7)
    points, covariances = triangulate(RIG, labels.pixels[0], labels.pixels[1], sigma.T)
    exact = refine_pose(RIG, body, labels.pixels, sigma, seen, fit_pose(body, points, covariances))
    np.testing.assert_allclose(exact.position, POSE[0], atol=1e-6)
    rng = np.random.default_rng(3)
    truth = euler_to_matrix(POSE[1])
    turns, positions, predicted = {"fit": [], "refined": []}, {"fit": [], "refined": []}, None
    for _ in range(300):
        noisy = labels.pixels + rng.normal(0, 0.7, labels.pixels.shape)
        points, covariances = triangulate(RIG, noisy[0], noisy[1], sigma.T)
        fitted = fit_pose(body, points, covariances)
        refined = refine_pose(RIG, body, noisy, sigma, seen, fitted)
        for key, pose in (("fit", fitted), ("refined", refined)):
            turns[key].append(geodesic_deg(pose.rotation, truth))
            positions[key].append(pose.position)
        predicted = refined.sigma_m
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in turns.items()}
    assert rms["refined"] < 0.6 * rms["fit"]
    spread = {k: np.linalg.norm(np.std(v, axis=0)) for k, v in positions.items()}
    assert spread["refined"] <= 1.05 * spread["fit"]
    np.testing.assert_allclose(predicted, np.std(positions["refined"], axis=0), rtol=0.25)


def test_a_refinement_without_a_well_posed_answer_keeps_the_triangulated_fit():
    """Detections all on one pixel (what a wrecked image can give) pin nothing: the fit
    would walk tens of metres down the line of sight to shrink the aircraft onto it, far
    beyond the start's σ, so the refinement returns its start, whose σ stays finite."""
    _, body = template("a10")
    labels = project_landmarks(RIG, *POSE, body)
    seen = np.ones(len(body), dtype=bool)
    sigma = np.full((2, len(body)), 0.7)
    points, covariances = triangulate(RIG, labels.pixels[0], labels.pixels[1], sigma.T)
    start = fit_pose(body, points, covariances)
    collapsed = np.broadcast_to(labels.pixels[:, :1], labels.pixels.shape)
    found = refine_pose(RIG, body, collapsed, sigma, seen, start)
    assert found is start and np.isfinite(found.sigma_m).all()


def _exact_maps(rig, body, stride=4):
    """The heat maps and offsets a perfect network gives for ``body`` at POSE (one pair)."""
    return perfect_heat_maps(rig, *POSE, body, stride)


def test_a_model_of_several_families_fits_each_pair_with_its_own_template():
    import torch

    from stereo_lightning.keypoints.estimator import KeypointGeometry

    _, a10 = template("a10")
    _, fighter = template("fighter")
    assert len(fighter) < len(a10)  # the fighter's pair leaves the last heat maps unused
    heat, offsets = _exact_maps(RIG, fighter)
    pad = len(a10) - len(fighter)  # the network has as many maps as the largest family
    heat = torch.cat([heat, torch.full((2, pad, *heat.shape[-2:]), -9.0)], dim=1)
    offsets = torch.cat([offsets, torch.zeros((2, 2 * pad, *offsets.shape[-2:]))], dim=1)
    geometry = KeypointGeometry(RIG, ["a10", "fighter"], (RIG.width, RIG.height), 4)
    right = geometry.poses(heat, offsets, families=["fighter"])
    assert np.linalg.norm(right["position"][0] - POSE[0]) < 0.01
    assert right["used"][0] == len(fighter)
    wrong = geometry.poses(heat, offsets, families=["a10"])
    assert np.linalg.norm(wrong["position"][0] - POSE[0]) > 0.05

"""The stereo rig's geometry: intrinsics, poses, projection, disparity, triangulation."""

import numpy as np
import pytest

from stereo_lightning.studio.camera import LEFT, RIGHT, StereoRig, rotation_matrix

RIG = StereoRig(640, 360, 90.0, 2.0)


def test_intrinsics_of_the_default_rig():
    assert RIG.focal_px == pytest.approx(320.0)  # 90° across 640 px
    assert RIG.principal_point == (320.0, 180.0)
    assert RIG.K[0, 0] == RIG.K[1, 1] == pytest.approx(320.0)
    assert RIG.vfov_deg == pytest.approx(np.degrees(2 * np.arctan(180 / 320)))


def test_poses_put_the_cameras_at_plus_and_minus_half_baseline_looking_along_x():
    for side, y in ((LEFT, 1.0), (RIGHT, -1.0)):
        pose = RIG.pose(side)
        assert np.allclose(pose[:3, 3], (0, y, 0))
        assert np.allclose(pose[:3, 2], (1, 0, 0))  # optical axis = world +X
        assert np.allclose(pose[:3, 1], (0, 0, -1))  # image down = world −Z
        blender = RIG.blender_pose(side)
        assert np.allclose(blender[:3, :3], rotation_matrix(90, 0, -90))


def test_optical_axis_point_lands_on_the_principal_point():
    for side in (LEFT, RIGHT):
        point = RIG.centre(side) + np.array([15.0, 0.0, 0.0])
        pixel, depth = RIG.project(point, side)
        assert np.allclose(pixel, RIG.principal_point)
        assert depth == pytest.approx(15.0)


def test_left_in_world_is_left_in_the_image_and_up_is_up():
    pixel, _ = RIG.project((10.0, 5.0, 3.0), LEFT)  # +Y is left, +Z up
    assert pixel[0] < RIG.principal_point[0] and pixel[1] < RIG.principal_point[1]


def test_projection_round_trips_through_back_projection():
    rng = np.random.default_rng(0)
    points = rng.uniform((5, -10, -8), (60, 10, 8), size=(200, 3))
    for side in (LEFT, RIGHT):
        pixels, depth = RIG.project(points, side)
        assert np.allclose(RIG.back_project(pixels, depth, side), points)


def test_disparity_is_f_b_over_z_and_triangulation_inverts_it():
    rng = np.random.default_rng(1)
    points = rng.uniform((12, -8, -5), (50, 8, 5), size=(100, 3))
    left, depth = RIG.project(points, LEFT)
    right, _ = RIG.project(points, RIGHT)
    assert np.allclose(left[:, 0] - right[:, 0], 320.0 * 2.0 / points[:, 0])
    assert np.allclose(RIG.disparity(depth), left[:, 0] - right[:, 0])
    assert np.allclose(left[:, 1], right[:, 1])  # rectified: rows agree
    assert np.allclose(RIG.triangulate(left, right), points)


def test_depth_resolution_matches_the_spec():
    # docs/thesis.md §1: at 320 px and 90°, one pixel of disparity is ~45 cm at 12 m, 7.8 m at 50 m.
    rig = StereoRig(320, 180, 90.0, 2.0)
    for z, step in ((12.0, 0.45), (20.0, 1.25), (50.0, 7.8)):
        assert z**2 / (rig.focal_px * rig.baseline_m) == pytest.approx(step, abs=0.02)


def test_sphere_visibility_is_exact_at_the_image_edge():
    # The right camera (at y = −1) bounds the +Y side for the pair: a sphere whose centre is r
    # inside the border plane of its image touches the border and is still fully visible.
    rig = StereoRig(320, 180, 60.0, 2.0)
    x, r = 30.0, 1.0
    half = np.radians(30.0)
    y_edge = -1.0 + x * np.tan(half) - r / np.cos(half)
    assert rig.frustum_clearance(np.array([x, y_edge, 0.0]), RIGHT) == pytest.approx(r)
    tangent, _ = rig.project(np.array([x, y_edge + r / np.cos(half), 0.0]), RIGHT)
    assert tangent[0] == pytest.approx(0.0, abs=1e-9)  # that ray runs along u = 0
    assert rig.sphere_fully_visible(np.array([[x, y_edge - 1e-6, 0.0]]), r)[0]
    assert not rig.sphere_fully_visible(np.array([[x, y_edge + 1e-3, 0.0]]), r)[0]
    assert not rig.sphere_fully_visible(np.array([[x, 0.0, 0.0]]), 20.0)[0]  # too big
    assert not rig.sphere_fully_visible(np.array([[-x, 0.0, 0.0]]), r)[0]  # behind


def test_rotation_convention_is_z_y_x():
    assert np.allclose(rotation_matrix(0, 0, 90) @ (1, 0, 0), (0, 1, 0))  # yaw about +Z
    assert np.allclose(rotation_matrix(90, 0, 0) @ (0, 1, 0), (0, 0, 1))  # roll about +X
    assert np.allclose(rotation_matrix(0, 90, 0) @ (0, 0, 1), (1, 0, 0))  # pitch about +Y
    r = rotation_matrix(10, 20, 30)
    assert np.allclose(
        r, rotation_matrix(0, 0, 30) @ rotation_matrix(0, 20, 0) @ rotation_matrix(10, 0, 0)
    )


def test_a_spheres_image_centre_lies_beyond_its_projected_centre_off_axis():
    rig = StereoRig(320, 180, 90.0, 2.0)
    on_axis = rig.centre("left") + np.array([20.0, 0.0, 0.0])
    np.testing.assert_allclose(rig.sphere_image_centre(on_axis, "left", 4.0), rig.principal_point)
    off_axis = np.array([20.0, 6.0, 4.0])
    projected, _ = rig.project(off_axis, "left")
    image_centre = rig.sphere_image_centre(off_axis, "left", 4.0)
    outward = projected - np.array(rig.principal_point)
    shift = image_centre - projected
    assert 1.0 < np.linalg.norm(shift) < 3.0  # 2.1 px for a 4 m sphere at 22 m, 16° off axis
    np.testing.assert_allclose(shift / np.linalg.norm(shift), outward / np.linalg.norm(outward))
    # A point-sized sphere's image centre is its projection.
    np.testing.assert_allclose(rig.sphere_image_centre(off_axis, "left", 1e-6), projected)

"""The procedural receiver: A-10 dimensions, centred on its reference point, sane parts."""

import itertools

import numpy as np
import pytest

from stereo_lightning.studio import aircraft
from stereo_lightning.studio.aircraft import Part, key_points, rotation_matrix


def test_bounding_box_has_the_a10_dimensions_and_is_centred_on_the_reference_point():
    lo, hi = aircraft.bounding_box()
    np.testing.assert_allclose(hi - lo, [16.26, 17.53, 4.47], atol=1e-9)
    np.testing.assert_allclose((lo + hi) / 2, [0.0, 0.0, 0.0], atol=1e-9)


def test_nose_faces_minus_x_and_fins_stand_up_at_the_tail():
    points = key_points()
    lo, hi = aircraft.bounding_box()
    assert points["nose"][0] == pytest.approx(lo[0])
    assert points["tail"][0] > 0.8 * hi[0]
    for side, sign in (("left", 1), ("right", -1)):
        assert points[f"{side}_wingtip"][1] == pytest.approx(sign * 17.53 / 2)
        assert points[f"{side}_fin_top"][2] == pytest.approx(hi[2])
        assert points[f"{side}_fin_top"][0] > 0  # aft of the reference point
        assert np.sign(points[f"{side}_engine"][1]) == sign
        assert points[f"{side}_engine"][2] > points["fuselage_centre"][2]  # high on the fuselage
        assert 0 < sign * points[f"{side}_mid_wing"][1] < sign * points[f"{side}_wingtip"][1]


def test_every_key_point_lies_inside_the_bounding_box():
    lo, hi = aircraft.bounding_box()
    for name, point in key_points().items():
        assert np.all(point >= lo - 1e-9) and np.all(point <= hi + 1e-9), name


def test_key_points_are_copies():
    points = key_points()
    points["nose"][0] = 99.0
    assert key_points()["nose"][0] != 99.0


def test_parts_are_left_right_symmetric():
    parts = {p.name: p for p in aircraft.RECEIVER_PARTS}
    for name, part in parts.items():
        if name.startswith("left") or "_left" in name:
            mirror = parts[name.replace("left", "right")]
            left_vertices = part.mesh()[0]
            right_vertices = mirror.mesh()[0]
            mirrored = right_vertices * [1, -1, 1]
            for corner in (np.min, np.max):
                np.testing.assert_allclose(corner(left_vertices, 0), corner(mirrored, 0), atol=1e-9)


def test_meshes_have_valid_faces_and_outward_normals():
    for part in aircraft.RECEIVER_PARTS:
        vertices, faces = part.mesh()
        assert all(0 <= i < len(vertices) for face in faces for i in face), part.name
        # Closed and outward: the signed volume (divergence theorem over fan triangles) is > 0.
        volume = 0.0
        for face in faces:
            a = vertices[face[0]]
            for b, c in itertools.pairwise(face[1:]):
                volume += np.dot(a, np.cross(vertices[b], vertices[c])) / 6
        assert volume > 0, part.name


def test_rotation_matrix_follows_the_contract_convention():
    # Yaw 90° turns +X into +Y; pitch 90° turns +X into −Z; roll 90° turns +Y into +Z.
    np.testing.assert_allclose(rotation_matrix((0, 0, 90)) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(rotation_matrix((0, 90, 0)) @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(rotation_matrix((90, 0, 0)) @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    r = rotation_matrix((10, 20, 30))
    np.testing.assert_allclose(
        r, rotation_matrix((0, 0, 30)) @ rotation_matrix((0, 20, 0)) @ rotation_matrix((10, 0, 0))
    )


def test_bad_parts_are_refused():
    with pytest.raises(ValueError, match="unknown shape"):
        Part("x", "torus", (0, 0, 0), (1, 1, 1), (1, 1, 1))
    with pytest.raises(ValueError, match="positive"):
        Part("x", "box", (0, 0, 0), (1, 0, 1), (1, 1, 1))


def test_smooth_flags_cover_every_face():
    for part in aircraft.RECEIVER_PARTS:
        flags = part.smooth_faces()
        assert len(flags) == len(part.mesh()[1]), part.name
        assert any(flags) == (part.shape in ("ellipsoid", "cylinder_x")), part.name

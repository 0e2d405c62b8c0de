"""Where the subject goes: sphere grid, single positions, rotations, trajectories."""

import numpy as np
import pytest
from scipy import stats

from stereo_lightning.studio.camera import StereoRig, rotation_matrix
from stereo_lightning.studio.config import SphereGridConfig, load_config
from stereo_lightning.studio.samplers import (
    ReceiverOutline,
    ReceiverVisibility,
    SamplingError,
    procedural_receiver_outline,
    sample_rotation,
    sample_single_position,
    sphere_grid,
)
from stereo_lightning.studio.trajectories import VARIANTS, positions_at, sample_trajectory
from tests.helpers import REPO

RIG = StereoRig(640, 360, 90.0, 2.0)
RECEIVER = ReceiverVisibility(RIG, procedural_receiver_outline())


def test_sphere_grid_follows_thesis_2_2_1():
    config = load_config(REPO / "configs/render/sphere.yaml")
    rig = StereoRig.from_config(config.camera)
    radius = config.scene.sphere_radius_m
    centres = sphere_grid(rig, config.sampling.sphere_grid, radius)
    assert len(centres) == config.count == 230  # the thesis: 229 with its (unknown) camera
    assert set(np.unique(centres[:, 0])) == {20.0, 24.0, 28.0, 32.0, 36.0, 40.0, 44.0}
    assert np.all(centres == np.round(centres))  # whole metres
    assert rig.sphere_fully_visible(centres, radius).all()
    for x in np.unique(centres[:, 0]):
        plane = centres[centres[:, 0] == x]
        # Sweep: bottom-right first, right to left (+Y is left), then bottom to top.
        assert np.all(np.diff(plane[:, 2]) >= 0)
        rows = [plane[plane[:, 2] == z] for z in np.unique(plane[:, 2])]
        assert all(np.all(np.diff(row[:, 1]) == 4.0) for row in rows)
        assert np.all(np.diff(np.unique(plane[:, 2])) == 4.0)
        y0, z0 = plane[0, 1], plane[0, 2]
        assert (y0, z0) == (plane[:, 1].min(), plane[:, 2].min())
        # The start is the first whole metre from the bottom right where the sphere fits,
        # and no further grid point fits on the far sides.
        assert not rig.sphere_fully_visible(np.array([[x, y0 - 1, z0]]), radius)[0]
        assert not rig.sphere_fully_visible(np.array([[x, y0, z0 - 1]]), radius)[0]
        top_left = (x, plane[:, 1].max() + 4, plane[:, 2].max() + 4)
        assert not rig.sphere_fully_visible(np.array([[x, top_left[1], z0]]), radius)[0]
        assert not rig.sphere_fully_visible(np.array([[x, y0, top_left[2]]]), radius)[0]
    assert len(sphere_grid(RIG, SphereGridConfig(), radius)) > 230  # a wider lens holds more
    assert len(sphere_grid(rig, SphereGridConfig(), 1.0)) > 230  # and a smaller sphere


def test_sphere_grid_refuses_a_range_where_nothing_fits():
    with pytest.raises(SamplingError, match="sphere_grid"):
        sphere_grid(StereoRig(64, 36, 1.0, 2.0), SphereGridConfig(20, 24, 4), 1.0)


def test_rotations_are_uniform_in_the_noise_box():
    rotations = np.array([sample_rotation(3, i, 5.0) for i in range(2000)])
    assert np.all(np.abs(rotations) <= 5.0)
    for axis in range(3):
        assert stats.kstest(rotations[:, axis], stats.uniform(-5, 10).cdf).pvalue > 1e-3
    assert np.all(sample_rotation(3, 0, 0.0) == 0.0)


@pytest.fixture(scope="module")
def single_positions():
    rotations = [sample_rotation(11, i, 5.0) for i in range(1500)]
    positions = np.array(
        [
            sample_single_position(11, i, (12.0, 20.0), r, RIG, RECEIVER)
            for i, r in enumerate(rotations)
        ]
    )
    return positions, np.array(rotations)


def test_single_positions_are_in_range_and_visible(single_positions):
    positions, rotations = single_positions
    assert np.all((positions[:, 0] >= 12.0) & (positions[:, 0] <= 20.0))
    matrices = np.array([rotation_matrix(*r) for r in rotations])
    assert RECEIVER.visible(positions, matrices).all()
    # Repeatable per index, whatever was sampled before.
    again = sample_single_position(11, 7, (12.0, 20.0), rotations[7], RIG, RECEIVER)
    assert np.array_equal(again, positions[7])


def test_single_position_marginals_match_the_thesis_figures(single_positions):
    positions, _ = single_positions
    x, y, z = positions.T
    assert stats.kstest(x, stats.uniform(12, 8).cdf).pvalue > 1e-3  # X uniform (fig. 6)
    for values in (y, z):  # Y and Z peaked at 0 (fig. 6): more mass near 0 than at the edges
        edge = np.abs(values).max()
        centre = np.mean(np.abs(values) < edge / 3)
        outer = np.mean(np.abs(values) > 2 * edge / 3)
        assert centre > 2 * outer
        assert abs(np.median(values)) < 0.1 * edge
    assert 6.0 < np.abs(y).max() < 16.0 and 4.0 < np.abs(z).max() < 12.0


def test_receiver_needs_both_wings_and_the_body_in_both_views():
    body = [(-4.0, 0, 0), (0.0, 0, 0), (4.0, 0, 0), (1.0, 0, 1), (2.0, 0, 1)]
    near_wing = [(0.0, -3.0, 0.0), (0.0, -1.5, 0.0)]

    def outline(far_y):
        named = dict(zip(["nose", "fuselage_centre", "tail", "a", "b"], body, strict=True))
        named.update(
            right_wingtip=near_wing[0],
            right_mid_wing=near_wing[1],
            left_wingtip=(0.0, far_y, 0.0),
            left_mid_wing=(0.0, far_y, 0.0),
        )
        return ReceiverVisibility(RIG, ReceiverOutline.from_key_points(named))

    at = np.array([[15.0, 0.0, 0.0]])
    assert outline(3.0).visible(at, np.eye(3))[0]
    # 7 of 9 points in view, but no part of the left wing: rejected.
    assert not outline(100.0).visible(at, np.eye(3))[0]
    assert not RECEIVER.visible(np.array([[15.0, 40.0, 0.0]]), np.eye(3))[0]
    assert not RECEIVER.visible(np.array([[-15.0, 0.0, 0.0]]), np.eye(3))[0]


def test_sampler_refuses_a_range_where_the_receiver_cannot_fit():
    with pytest.raises(SamplingError, match=r"^sampling.x_range_m"):
        sample_single_position(0, 0, (0.2, 0.3), np.zeros(3), RIG, RECEIVER)


@pytest.mark.parametrize("name", ["12-50", "12-20"])
def test_trajectories_follow_thesis_4_2_2(name):
    variant = VARIANTS[name]
    x_range = (12.0, 50.0) if name == "12-50" else (12.0, 20.0)
    runs = [
        sample_trajectory(5, i, variant, x_range, np.zeros(3), RIG, RECEIVER) for i in range(300)
    ]
    times = np.array(variant.times_s)
    assert np.allclose(times, (0, 1, 2, 3) if name == "12-50" else (0, 0.25, 0.5, 0.75))
    for run in runs:
        p0 = run.omega + variant.offset_m
        assert np.allclose(
            run.positions, run.a0 * times[:, None] ** 2 + run.v0 * times[:, None] + p0
        )
        assert np.allclose(run.positions, positions_at(times, p0, run.v0, run.a0))
        assert np.all((run.v0 >= (-1.0, 0.025, 0.0625)) & (run.v0 <= (-0.25, 0.1, 0.25)))
        assert run.a0[1] == 0.0
        assert RECEIVER.visible(run.positions, np.eye(3)).all()  # every frame
        assert RECEIVER.visible(run.omega[None], np.eye(3))[0]
        assert np.array_equal(run.label, run.positions[-1])
    omega_x = np.array([run.omega[0] for run in runs])
    low, high = (12.0, 15.0) if name == "12-20" else (12.0, 37.0)
    assert omega_x.min() >= low and omega_x.max() <= high
    a0 = np.array([run.a0 for run in runs])
    assert 0.3 < a0[:, 0].std() < 0.5 and 0.07 < a0[:, 2].std() < 0.13
    assert np.abs(a0[:, [0, 2]].mean(axis=0)).max() < 0.06

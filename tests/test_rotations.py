"""The attitude convention and the rotation errors."""

import numpy as np
import pytest

from stereo_lightning.rotations import (
    euler_to_matrix,
    geodesic_deg,
    matrix_to_euler,
    rotation_metrics,
    wrap_deg,
)


def elementary(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [k for k in range(3) if k != axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    if axis == 1:  # about +Y the signs run the other way round (right hand)
        m[i, j], m[j, i] = s, -s
    return m


def test_the_matrix_is_yaw_then_pitch_then_roll_applied_to_the_body():
    roll, pitch, yaw = 10.0, -20.0, 30.0
    expected = elementary(2, yaw) @ elementary(1, pitch) @ elementary(0, roll)
    np.testing.assert_allclose(euler_to_matrix([roll, pitch, yaw]), expected, atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([0, 0, 90]) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix([0, 90, 0]) @ [1, 0, 0], [0, 0, -1], atol=1e-12)


def test_euler_round_trips_through_the_matrix_and_batches():
    rng = np.random.default_rng(0)
    angles = np.column_stack([rng.uniform(-179, 179, 50), rng.uniform(-89, 89, 50),
                              rng.uniform(-179, 179, 50)])  # fmt: skip
    np.testing.assert_allclose(matrix_to_euler(euler_to_matrix(angles)), angles, atol=1e-9)
    assert euler_to_matrix(angles).shape == (50, 3, 3)


def test_the_geodesic_angle_is_the_turn_between_two_attitudes():
    a = euler_to_matrix([3.0, -4.0, 5.0])
    turn = elementary(0, 7.0)  # 7° about any axis, applied after
    assert geodesic_deg(turn @ a, a) == pytest.approx(7.0)
    assert geodesic_deg(a, a) == pytest.approx(0.0, abs=1e-6)


def test_per_angle_errors_wrap_and_the_metrics_are_the_hand_computed_ones():
    assert wrap_deg(350.0) == pytest.approx(-10.0)
    assert wrap_deg(-190.0) == pytest.approx(170.0)
    true = np.array([[0, 0, 179.0], [0, 0, 0]])
    predicted = np.array([[0, 0, -179.0], [0, 0, 4.0]])  # 2° across the wrap, then 4°
    m = rotation_metrics(predicted, true)
    assert m["yaw_rmse_deg"] == pytest.approx(np.sqrt((4 + 16) / 2))
    assert m["rotation_rmse_deg"] == pytest.approx(np.sqrt((4 + 16) / 2))
    assert m["roll_rmse_deg"] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="differ"):
        rotation_metrics(predicted, true[:1])

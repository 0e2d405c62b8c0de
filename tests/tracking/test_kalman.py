"""The constant-velocity tracker and its smoother on simulated trajectories."""

import numpy as np
import pytest

from stereo_lightning.tracking.kalman import Measurement, MotionModel, Tracker, smooth, track

TIMES = np.arange(8) * 0.25
SIGMA = np.array([0.10, 0.05, 0.05])


def trajectories(count: int, seed: int = 0):
    """Receivers closing at a few tenths of a m/s with small accelerations, as the studio's
    trajectories do, and per-frame estimates with the given σ."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        p0 = rng.uniform([14, -2, -1], [18, 2, 1])
        v0 = rng.uniform([-1.0, 0.0, 0.0], [-0.25, 0.1, 0.25])
        a0 = rng.normal(0, [0.4, 0.0, 0.1])
        truth = p0 + v0 * TIMES[:, None] + a0 * TIMES[:, None] ** 2
        measured = truth + rng.normal(size=truth.shape) * SIGMA
        frames = [Measurement(t, m, np.zeros(3), SIGMA) for t, m in zip(TIMES, measured,
                                                                        strict=True)]  # fmt: skip
        yield truth, frames


def test_the_last_frame_is_closer_than_its_own_estimate_and_sigma_covers_it():
    tracked, single, covered = [], [], []
    for truth, frames in trajectories(400):
        last = track(frames)[-1]
        tracked.append(np.linalg.norm(last.position - truth[-1]))
        single.append(np.linalg.norm(frames[-1].position - truth[-1]))
        covered.append(np.abs(last.position - truth[-1]) <= last.sigma_m)
    assert np.sqrt(np.mean(np.square(tracked))) < 0.9 * np.sqrt(np.mean(np.square(single)))
    coverage = float(np.mean(covered))
    assert 0.60 <= coverage <= 0.80, coverage


def test_the_smoother_ends_where_the_filter_does_and_is_closer_before():
    filtered_mid, smoothed_mid = [], []
    for truth, frames in trajectories(200, seed=1):
        filtered, smoothed = track(frames), smooth(frames)
        np.testing.assert_allclose(smoothed[-1].position, filtered[-1].position)
        filtered_mid.append(np.linalg.norm(filtered[3].position - truth[3]))
        smoothed_mid.append(np.linalg.norm(smoothed[3].position - truth[3]))
    assert np.mean(np.square(smoothed_mid)) < 0.8 * np.mean(np.square(filtered_mid))


def test_a_gross_frame_is_gated_out_and_a_lost_track_starts_again():
    truth, frames = next(trajectories(1, seed=2))
    frames[4] = Measurement(TIMES[4], truth[4] + [6.0, 0.0, 0.0], np.zeros(3), SIGMA)
    out = track(frames)
    assert not out[4].fused and np.linalg.norm(out[4].position - truth[4]) < 0.3
    assert all(o.fused for i, o in enumerate(out) if i != 4)
    jumped = [Measurement(t, f.position + ([9.0, 0, 0] if i >= 3 else 0), f.attitude_deg,
                          f.sigma_m) for i, (t, f) in enumerate(zip(TIMES, frames,
                                                                    strict=True))]  # fmt: skip
    model = MotionModel(max_rejected=2)
    out = track(jumped, model)
    assert [o.fused for o in out[3:6]] == [False, False, True] and out[5].restarted
    assert np.linalg.norm(out[-1].position - (truth[-1] + [9.0, 0, 0])) < 0.5


def test_frames_out_of_time_order_are_refused():
    tracker = Tracker()
    tracker.update(Measurement(1.0, np.zeros(3) + 15, np.zeros(3), SIGMA))
    with pytest.raises(ValueError, match="time order"):
        tracker.update(Measurement(0.5, np.zeros(3) + 15, np.zeros(3), SIGMA))

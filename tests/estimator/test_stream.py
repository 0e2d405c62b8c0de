"""estimator.stream: each frame's answer fused into a track, whose prediction windows the
next frame's SGBM."""

import numpy as np
import pytest

from stereo_lightning.estimator.stream import PRIOR_SIGMAS, StreamEstimator


class FakeEstimator:
    """Answers a fixed approach at 1 m/s, remembering the prior it was given each frame."""

    def __init__(self, windowed=True):
        self.priors = []
        margin = 1.0 if windowed else None
        classical = type("Classical", (), {"window_margin_m": margin})()
        self.hybrid = type("Hybrid", (), {"estimator": classical})()

    def estimate(self, left, right, prior=None):
        self.priors.append(prior)
        x = 20.0 - len(self.priors) / 30.0
        return {"position": [x, 0.5, -1.0], "attitude_deg": [1.0, 2.0, 3.0],
                "sigma_m": [0.05, 0.05, 0.05], "timings_ms": {"total_ms": 1.0}}  # fmt: skip


def test_the_tracks_prediction_is_the_next_frames_prior_and_a_reset_drops_it():
    fake = FakeEstimator()
    stream = StreamEstimator(fake)
    frames = [stream(None, None, i / 30.0) for i in range(5)]
    assert fake.priors[0] is None and all(p is not None for p in fake.priors[1:])
    position, rotation, margin = fake.priors[-1]
    assert position[0] == pytest.approx(frames[-2]["tracked"]["position"][0], abs=0.05)
    assert np.allclose(rotation @ rotation.T, np.eye(3))
    assert 1.0 < margin <= 1.0 + PRIOR_SIGMAS * 0.1
    assert frames[0]["tracked"]["restarted"] and all(f["tracked"]["fused"] for f in frames)
    assert frames[-1]["timings_ms"]["frame_ms"] >= frames[-1]["timings_ms"]["track_ms"]
    # The tracked σ shrinks below the per-frame σ as the frames are fused.
    assert max(frames[-1]["tracked"]["sigma_m"]) < 0.05
    stream.reset()
    stream(None, None, 1.0)
    assert fake.priors[-1] is None


def test_without_a_windowed_finish_no_prior_is_given():
    fake = FakeEstimator(windowed=False)
    stream = StreamEstimator(fake)
    for i in range(3):
        stream(None, None, i / 30.0)
    assert fake.priors == [None, None, None]

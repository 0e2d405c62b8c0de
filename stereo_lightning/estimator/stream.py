"""Frames in time order, one tracked answer each: the estimator at camera rate.

``StreamEstimator(estimator)(left, right, time_s)`` runs the shipped estimator on the pair and
fuses its answer into a constant-velocity Kalman track (``tracking.kalman``). Once a track is
going, the track's prediction for the frame says where the receiver will be before the network
has looked: SGBM starts in that window at once, on the other core, beside the network, and its
cloud is kept wherever the network's trusted start asks for no pixel outside it
(``HybridPairPredictor``); the first frame of a track, or a start outside the prediction, is
sensed after the network as for a single pair.
"""

from __future__ import annotations

import time

import numpy as np

from stereo_lightning.rotations import euler_to_matrix
from stereo_lightning.tracking.kalman import Measurement, MotionModel, Tracker

# The prediction's window is the estimator's trusted margin grown by this many of the
# predicted position's σ (its largest axis), so the network's start falls inside it.
PRIOR_SIGMAS = 3.0


class StreamEstimator:
    """``stream(left, right, time_s)`` → the estimator's answer for the pair (``Estimator.
    estimate``'s dict) with ``tracked`` (the track after this frame: ``position``,
    ``attitude_deg``, ``sigma_m``, ``fused``, ``restarted``), ``sensed_ahead`` (SGBM ran
    beside the network in the prediction's window) and ``timings_ms`` that add ``track_ms``
    and ``frame_ms`` (the pair and the update, wall clock). ``reset()`` starts a new track."""

    def __init__(self, estimator, motion: MotionModel | None = None):
        self.estimator = estimator
        self.tracker = Tracker(motion or MotionModel())

    def reset(self) -> None:
        self.tracker.reset()

    def prior(self, time_s: float):
        """(position, body → world rotation, margin m) the track predicts at ``time_s``;
        None without a track or a windowed finish."""
        hybrid = self.estimator.hybrid
        if self.tracker.state is None or hybrid is None:
            return None
        base = hybrid.estimator.window_margin_m
        if base is None:
            return None
        mean, covariance = self.tracker.predict(time_s)
        sigma = np.sqrt(np.maximum(covariance[:3, 0, 0], 0.0))
        return mean[:3, 0], euler_to_matrix(mean[3:, 0]), base + PRIOR_SIGMAS * float(sigma.max())

    def __call__(self, left: np.ndarray, right: np.ndarray, time_s: float) -> dict:
        began = time.perf_counter()
        found = self.estimator.estimate(left, right, prior=self.prior(time_s))
        updated = time.perf_counter()
        track = self.tracker.update(
            Measurement(time_s, np.asarray(found["position"]), np.asarray(found["attitude_deg"]),
                        np.asarray(found["sigma_m"]))
        )  # fmt: skip
        ended = time.perf_counter()
        found["tracked"] = {
            "position": [float(v) for v in track.position],
            "attitude_deg": [float(v) for v in track.attitude_deg],
            "sigma_m": [float(v) for v in track.sigma_m],
            "fused": bool(track.fused),
            "restarted": bool(track.restarted),
        }
        found["timings_ms"]["track_ms"] = round(1e3 * (ended - updated), 3)
        found["timings_ms"]["frame_ms"] = round(1e3 * (ended - began), 3)
        return found

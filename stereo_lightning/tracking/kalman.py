"""A constant-velocity Kalman filter over position and attitude, and its offline smoother.

Each of the six coordinates (x, y, z in metres; roll, pitch, yaw in degrees) is a position and
a rate driven by white acceleration (the piecewise-constant model: Q = q²·[[dt⁴/4, dt³/2],
[dt³/2, dt²]]); a frame's estimate, with its per-axis σ as the measurement noise, updates them.
The coordinates are independent given a diagonal measurement noise, so six two-state filters
are the whole twelve-state filter. A frame whose position innovation lies beyond the gate
(Mahalanobis distance² over the three position axes above ``gate_chi2``) is not fused; after
``max_rejected`` such frames in a row the track is lost and starts again from the frame.

Pure numpy: no torch, no bpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")
# χ² with 3 degrees of freedom at 0.997: a 3σ gate on a position innovation.
GATE_CHI2_3DOF = 14.16


@dataclass(frozen=True)
class MotionModel:
    """``acceleration_sigma``: per coordinate, the white acceleration's σ (m/s², deg/s²);
    ``rate_sigma``: the prior σ of a rate where a track starts (m/s, deg/s);
    ``attitude_sigma_deg``: the measurement σ of each attitude angle (the estimators give
    σ of position only)."""

    acceleration_sigma: tuple[float, ...] = (2.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    rate_sigma: tuple[float, ...] = (1.0, 0.5, 0.5, 2.0, 2.0, 2.0)
    attitude_sigma_deg: float = 1.0
    gate_chi2: float = GATE_CHI2_3DOF
    max_rejected: int = 2

    def __post_init__(self):
        if len(self.acceleration_sigma) != 6 or len(self.rate_sigma) != 6:
            raise ValueError("a motion model has six accelerations and six rate σs")
        if min(self.acceleration_sigma) < 0 or min(self.rate_sigma) <= 0:
            raise ValueError("σs of a motion model must be positive")


@dataclass(frozen=True)
class Measurement:
    """One frame's estimate: position (3,) m, attitude (3,) deg, σ (3,) m of the position."""

    time_s: float
    position: np.ndarray
    attitude_deg: np.ndarray
    sigma_m: np.ndarray

    def values(self) -> np.ndarray:
        return np.concatenate([self.position, self.attitude_deg]).astype(float)

    def variances(self, model: MotionModel) -> np.ndarray:
        sigma = np.concatenate([self.sigma_m, np.full(3, model.attitude_sigma_deg)])
        return np.asarray(sigma, dtype=float) ** 2


@dataclass
class TrackEstimate:
    """The track after one frame: position, attitude and their σ, and what the frame did."""

    time_s: float
    position: np.ndarray
    attitude_deg: np.ndarray
    sigma_m: np.ndarray
    sigma_deg: np.ndarray
    fused: bool  # the frame's measurement was used (not gated out)
    restarted: bool  # the track started (first frame, or lost) at this frame


@dataclass
class _State:
    time_s: float
    mean: np.ndarray  # (6, 2): value and rate per coordinate
    covariance: np.ndarray  # (6, 2, 2)
    rejected: int = 0


def _transition(dt: float) -> np.ndarray:
    return np.array([[1.0, dt], [0.0, 1.0]])


def _process_noise(model: MotionModel, dt: float) -> np.ndarray:
    q = np.asarray(model.acceleration_sigma, dtype=float) ** 2
    block = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    return q[:, None, None] * block[None]


@dataclass
class Tracker:
    """``tracker.update(measurement)``: one frame in, one TrackEstimate out (causal)."""

    model: MotionModel = field(default_factory=MotionModel)
    state: _State | None = None

    def reset(self) -> None:
        self.state = None

    def _start(self, frame: Measurement) -> None:
        mean = np.stack([frame.values(), np.zeros(6)], axis=1)
        covariance = np.zeros((6, 2, 2))
        covariance[:, 0, 0] = frame.variances(self.model)
        covariance[:, 1, 1] = np.asarray(self.model.rate_sigma, dtype=float) ** 2
        self.state = _State(frame.time_s, mean, covariance)

    def predict(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The state's mean (6, 2) and covariance (6, 2, 2) carried to ``time_s``."""
        s = self.state
        dt = time_s - s.time_s
        if dt < 0:
            raise ValueError(f"frames must come in time order ({time_s} after {s.time_s})")
        f = _transition(dt)
        mean = s.mean @ f.T
        covariance = f @ s.covariance @ f.T + _process_noise(self.model, dt)
        return mean, covariance

    def update(self, frame: Measurement) -> TrackEstimate:
        if self.state is None:
            self._start(frame)
            return self._estimate(fused=True, restarted=True)
        mean, covariance = self.predict(frame.time_s)
        innovation = frame.values() - mean[:, 0]
        innovation_var = covariance[:, 0, 0] + frame.variances(self.model)
        distance2 = float(np.sum(innovation[:3] ** 2 / innovation_var[:3]))
        if not np.isfinite(distance2) or distance2 > self.model.gate_chi2:
            rejected = self.state.rejected + 1
            if rejected > self.model.max_rejected:  # lost: start again where the frame says
                self._start(frame)
                return self._estimate(fused=True, restarted=True)
            self.state = _State(frame.time_s, mean, covariance, rejected)
            return self._estimate(fused=False, restarted=False)
        gain = covariance[:, :, 0] / innovation_var[:, None]  # (6, 2)
        mean = mean + gain * innovation[:, None]
        covariance = covariance - gain[:, :, None] * covariance[:, 0, None, :]
        self.state = _State(frame.time_s, mean, covariance, 0)
        return self._estimate(fused=True, restarted=False)

    def _estimate(self, fused: bool, restarted: bool) -> TrackEstimate:
        s = self.state
        sigma = np.sqrt(np.maximum(s.covariance[:, 0, 0], 0.0))
        return TrackEstimate(s.time_s, s.mean[:3, 0].copy(), s.mean[3:, 0].copy(),
                             sigma[:3], sigma[3:], fused, restarted)  # fmt: skip


def track(frames: list[Measurement], model: MotionModel | None = None) -> list[TrackEstimate]:
    """The causal filter over a sequence: frame k's estimate sees frames 0…k."""
    tracker = Tracker(model or MotionModel())
    return [tracker.update(frame) for frame in frames]


def smooth(frames: list[Measurement], model: MotionModel | None = None) -> list[TrackEstimate]:
    """The offline (Rauch–Tung–Striebel) smoother over a whole sequence: every frame's estimate
    sees every frame; the last frame's equals the filter's. The filter's gating is kept (a
    gated frame is not fused here either), and a restart splits the sequence into segments
    smoothed apart."""
    model = model or MotionModel()
    tracker = Tracker(model)
    filtered, predicted, restarted, fused = [], [], [], []
    for frame in frames:
        before = None if tracker.state is None else tracker.predict(frame.time_s)
        estimate = tracker.update(frame)
        filtered.append((tracker.state.mean.copy(), tracker.state.covariance.copy()))
        predicted.append(before)
        restarted.append(estimate.restarted)
        fused.append(estimate.fused)
    out = [None] * len(frames)
    mean, covariance = filtered[-1]
    out[-1] = (mean, covariance)
    for k in range(len(frames) - 2, -1, -1):
        if restarted[k + 1]:  # a new segment: nothing later belongs to this one
            mean, covariance = filtered[k]
        else:
            f_mean, f_cov = filtered[k]
            p_mean, p_cov = predicted[k + 1]
            f = _transition(frames[k + 1].time_s - frames[k].time_s)
            gain = f_cov @ f.T @ np.linalg.inv(p_cov)  # (6, 2, 2)
            mean = f_mean + np.einsum("cij,cj->ci", gain, mean - p_mean)
            covariance = f_cov + gain @ (covariance - p_cov) @ np.transpose(gain, (0, 2, 1))
        out[k] = (mean, covariance)
    estimates = []
    for frame, (mean, covariance), used, begun in zip(frames, out, fused, restarted,
                                                      strict=True):  # fmt: skip
        sigma = np.sqrt(np.maximum(covariance[:, 0, 0], 0.0))
        estimates.append(TrackEstimate(frame.time_s, mean[:3, 0].copy(), mean[3:, 0].copy(),
                                       sigma[:3], sigma[3:], used, begun))  # fmt: skip
    return estimates

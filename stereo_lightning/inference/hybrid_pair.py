"""Learned start, classical finish, for one live pair: the estimator a controller would call.

``HybridPairPredictor(learned, estimator)(left, right)`` runs the learned pair predictor
(the stereo key-point model's ``KeypointPairPredictor``, or a pose CNN's ``PairPredictor``:
anything returning ``position``, ``attitude_deg`` and ``sigma_m``) and, beside it on a second
thread, SGBM and the sensed cloud (OpenCV and numpy's large operations let go of the GIL, so
on two cores the two halves overlap); then ICP from the learned estimate, and from its own
translation search unless the learned estimate vouches for itself (``low_confidence``
False). With an estimator that has a ``window_margin_m`` SGBM waits for the learned estimate
instead, and where it is trusted matches only the image box the receiver covers there
(``ClassicalEstimator.search_window``): less work, none of it beside the network. It
answers as the batch hybrid does (``classical.hybrid.decide``, the same rule and the same
output): ICP's better fit unless it has no cloud or flags itself, else the learned estimate
with its σ.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from stereo_lightning.classical.bias import ICP_PATHS, AxisBias
from stereo_lightning.classical.hybrid import Decision, decide
from stereo_lightning.classical.pipeline import NoReceiverError
from stereo_lightning.rotations import euler_to_matrix


class HybridPairPredictor:
    """``predictor(left, right)`` → dict of ``position`` (3,) m, ``attitude_deg`` (3,),
    ``sigma_m`` (3,), ``path`` (one of classical.hybrid.PATHS), ``learned_low_confidence``
    (the learned estimate flagged itself) and
    ``timings_ms`` for a pair of H×W×3 uint8 RGB images of the rig's size:
    ``learned_ms`` and ``sensing_ms`` (SGBM and the cloud; the two overlap
    unless the estimator searches a window, where sensing follows the learned answer),
    ``fit_ms`` (ICP, after both) and ``total_ms``, the pair's wall clock."""

    def __init__(
        self, learned, estimator, trust_sigma_m: float | None = None, bias: AxisBias | None = None
    ):
        """``bias``: ICP's systematic error, fitted on validation (``classical.bias``), taken
        off the answer wherever ICP's fit is it."""
        self.learned = learned
        self.estimator = estimator
        self.trust_sigma_m = trust_sigma_m  # as classical --trust-sigma-m
        self.bias = bias
        self._sensing = ThreadPoolExecutor(1, thread_name_prefix="sgbm")

    def __call__(self, left: np.ndarray, right: np.ndarray, right_error=None) -> dict:
        began = time.perf_counter()
        windowed = self.estimator.window_margin_m is not None
        sensing = None
        if not windowed:
            sensing = self._sensing.submit(self._sense, left, right, right_error)
        found = self.learned(left, right)
        learned_ms = 1e3 * (time.perf_counter() - began)
        position = np.asarray(found["position"], dtype=float)
        attitude = np.asarray(found.get("attitude_deg", np.zeros(3)), dtype=float)
        sigma = np.asarray(found.get("sigma_m", np.full(3, np.nan)), dtype=float)
        learned = Decision(position, attitude, sigma, "learned")
        trusted = not bool(found.get("low_confidence", True))  # as classical.hybrid reads it
        if self.trust_sigma_m is not None:
            trusted = trusted and bool(np.linalg.norm(sigma) <= self.trust_sigma_m)
        start = (position, euler_to_matrix(attitude))
        if sensing is None:
            window = self.estimator.search_window(start) if trusted else None
            sensed, sensing_ms = self._sense(left, right, right_error, window)
        else:
            sensed, sensing_ms = sensing.result()
        after_both = time.perf_counter()
        estimate = None
        if sensed is not None:
            estimate = self.estimator.fit(sensed, start=start, search=not trusted)
        decision = decide(estimate, learned, trusted)
        if self.bias is not None and decision.path in ICP_PATHS:
            decision = replace(decision, position=self.bias.correct(decision.position))
        end = time.perf_counter()
        return {
            "position": decision.position,
            "attitude_deg": decision.attitude_deg,
            "sigma_m": decision.sigma_m,
            "path": decision.path,
            "learned_low_confidence": bool(found.get("low_confidence", True)),
            "timings_ms": {
                "learned_ms": learned_ms,
                "sensing_ms": sensing_ms,
                "fit_ms": 1e3 * (end - after_both),
                "total_ms": 1e3 * (end - began),
            },
        }

    def _sense(self, left, right, right_error, window=None):
        began = time.perf_counter()
        # The pair comes as the network was trained on it, RGB; OpenCV's grey (what SGBM
        # matches, and what the batch pipeline reads from disk) weighs BGR.
        left, right = (
            np.ascontiguousarray(image[..., ::-1]) if image.ndim == 3 else image
            for image in (left, right)
        )
        try:
            sensed = self.estimator.sense(left, right, right_error, window)
        except NoReceiverError:
            sensed = None
        return sensed, 1e3 * (time.perf_counter() - began)

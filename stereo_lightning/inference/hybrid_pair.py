"""Learned start, classical finish, for one live pair: the estimator a controller would call.

``HybridPairPredictor(learned, estimator)(left, right)`` runs the learned pair predictor
(the stereo key-point model's ``KeypointPairPredictor``, or a pose CNN's ``PairPredictor``:
anything returning ``position``, ``attitude_deg`` and ``sigma_m``), then SGBM + ICP from its
own translation search and from the learned estimate, and answers as the batch hybrid does
(``classical.hybrid.decide``, the same rule and the same output): ICP's better fit unless it
has no cloud or flags itself, else the learned estimate with its σ.
"""

from __future__ import annotations

import time

import numpy as np

from stereo_lightning.classical.hybrid import Decision, decide
from stereo_lightning.classical.pipeline import NoReceiverError
from stereo_lightning.rotations import euler_to_matrix


class HybridPairPredictor:
    """``predictor(left, right)`` → dict of ``position`` (3,) m, ``attitude_deg`` (3,),
    ``sigma_m`` (3,), ``path`` (classical | classical-from-learned | learned) and
    ``timings_ms`` (learned, classical, total)."""

    def __init__(self, learned, estimator):
        self.learned = learned
        self.estimator = estimator

    def __call__(self, left: np.ndarray, right: np.ndarray, right_error=None) -> dict:
        began = time.perf_counter()
        found = self.learned(left, right)
        position = np.asarray(found["position"], dtype=float)
        attitude = np.asarray(found.get("attitude_deg", np.zeros(3)), dtype=float)
        sigma = np.asarray(found.get("sigma_m", np.full(3, np.nan)), dtype=float)
        learned = Decision(position, attitude, sigma, "learned")
        after_learned = time.perf_counter()
        try:
            estimate = self.estimator.estimate(
                left, right, right_error, start=(position, euler_to_matrix(attitude))
            )
        except NoReceiverError:
            estimate = None
        decision = decide(estimate, learned)
        end = time.perf_counter()
        return {
            "position": decision.position,
            "attitude_deg": decision.attitude_deg,
            "sigma_m": decision.sigma_m,
            "path": decision.path,
            "timings_ms": {
                "learned_ms": 1e3 * (after_learned - began),
                "classical_ms": 1e3 * (end - after_learned),
                "total_ms": 1e3 * (end - began),
            },
        }

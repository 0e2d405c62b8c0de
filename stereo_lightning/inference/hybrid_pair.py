"""Learned start, classical finish, for one live pair: the estimator a controller would call.

``HybridPairPredictor(learned, estimator)(left, right)`` runs the learned pair predictor
(the stereo key-point model's ``KeypointPairPredictor``, or a pose CNN's ``PairPredictor``:
anything returning ``position``, ``attitude_deg`` and ``sigma_m``) and, beside it on a second
thread, SGBM and the sensed cloud (OpenCV and numpy's large operations let go of the GIL, so
on two cores the two halves overlap); then ICP from the learned estimate, and from its own
translation search unless the learned estimate vouches for itself (``low_confidence``
False). With an estimator that has a ``window_margin_m`` SGBM waits for the learned estimate
instead and matches only the image box the receiver covers there, a wider one where the
estimate is not trusted (``ClassicalEstimator.search_window``): less work, none of it beside
the network. It
answers as the batch hybrid does (``classical.hybrid.decide``, the same rule and the same
output): ICP's better fit unless it has no cloud or flags itself, else the learned estimate
with its σ.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace

import cv2
import numpy as np

from stereo_lightning.classical.bias import ICP_PATHS, AxisBias
from stereo_lightning.classical.hybrid import Decision, decide
from stereo_lightning.classical.pipeline import NoReceiverError
from stereo_lightning.rotations import euler_to_matrix


class HybridPairPredictor:
    """``predictor(left, right)`` → dict of ``position`` (3,) m, ``attitude_deg`` (3,),
    ``sigma_m`` (3,), ``path`` (one of classical.hybrid.PATHS), ``learned_low_confidence``
    (the learned estimate flagged itself), ``learned_position`` and ``learned_sigma_m`` (the
    learned estimate itself, whatever answered: what the estimator averages with) and
    ``timings_ms`` for a pair of H×W×3 uint8 RGB images of the rig's size:
    ``learned_ms`` and ``sensing_ms`` (SGBM and the cloud; the two overlap
    unless the estimator searches a window, where sensing follows the learned answer),
    ``fit_ms`` (ICP, after both) and ``total_ms``, the pair's wall clock."""

    def __init__(
        self, learned, estimator, trust_sigma_m: float | None = None, bias: AxisBias | None = None,
        sparse_within_sigmas: float | None = None, search_when_flagged: bool = False,
    ):  # fmt: skip
        """``bias``: ICP's systematic error, fitted on validation (``classical.bias``), taken
        off the answer wherever ICP's fit is it; ``sparse_within_sigmas``: the opt-in rule for
        a fit flagged for its thin cloud alone (``classical.hybrid.decide``);
        ``search_when_flagged``: an untrusted start is refined as a trusted one is, on a cloud
        capped as its is, and ICP's translation search runs only where that fit flags itself
        (False: the search runs for every untrusted start, as in the batch hybrid)."""
        self.learned = learned
        self.estimator = estimator
        self.trust_sigma_m = trust_sigma_m  # as classical --trust-sigma-m
        self.bias = bias
        self.sparse_within_sigmas = sparse_within_sigmas
        self.search_when_flagged = search_when_flagged
        self._sensing = ThreadPoolExecutor(1, thread_name_prefix="sgbm")

    def __call__(self, left: np.ndarray, right: np.ndarray, right_error=None, prior=None) -> dict:
        """``prior``: where a tracker expects the receiver in this pair, (position, body →
        world rotation, margin m). A windowed estimator then senses that window at once, on
        the other core, beside the network, and keeps that cloud wherever the learned start
        is trusted and asks for no pixel outside the window (``estimator.stream``); ICP fits
        from the learned start as ever, so the answer stays the pair's own, not the track's
        (from the prior, ICP's answers moved 2.0 cm median, 9.4 cm p95, on 160 frames)."""
        began = time.perf_counter()
        ahead = self._start_ahead(left, right, right_error, prior)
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
        sensed, window = self._sensed(ahead, start, trusted, (left, right, right_error))
        after_both = time.perf_counter()
        estimate = None if sensed.points is None else self._fit(sensed.points, start, trusted)
        decision = decide(estimate, learned, trusted, self.sparse_within_sigmas)
        if self.bias is not None and decision.path in ICP_PATHS:
            decision = replace(decision, position=self.bias.correct(decision.position))
        end = time.perf_counter()
        return {
            "position": decision.position,
            "attitude_deg": decision.attitude_deg,
            "sigma_m": decision.sigma_m,
            "path": decision.path,
            "learned_low_confidence": bool(found.get("low_confidence", True)),
            "learned_position": position,
            "learned_sigma_m": sigma,
            "timings_ms": {
                "learned_ms": learned_ms,
                **found.get("timings_ms", {}),  # the learned estimator's own stages
                "sensing_ms": sensed.ms,
                **({} if sensed.points is None else sensed.points.timings_ms),  # SGBM, cloud
                "fit_ms": 1e3 * (end - after_both),
                "total_ms": 1e3 * (end - began),
            },
            "sgbm_row_step": 1 if window is None else window.row_step,
            "sensed_ahead": ahead is not None
            and ahead.window is not None
            and window is ahead.window,
        }

    def _fit(self, points, start, trusted: bool):
        """ICP from the learned start; with its own search too where the start is not
        trusted (only where the start's fit flags itself, with ``search_when_flagged``)."""
        if trusted or not self.search_when_flagged:
            return self.estimator.fit(points, start=start, search=not trusted)
        refined = self.estimator.fit(points, start=start, search=False)
        if not refined.low_confidence:
            return refined
        return self.estimator.fit(points, start=start, search=True)

    def _start_ahead(self, left, right, right_error, prior) -> _Ahead | None:
        """What runs beside the network: SGBM on the whole image (no window) or in the
        prior's window; None where the sensing must wait for it."""
        if self.estimator.window_margin_m is None:
            return _Ahead(None, self._sensing.submit(self._sense, left, right, right_error))
        if prior is None:
            return None
        position, rotation, margin = prior
        window = self.estimator.search_window((position, rotation), margin_m=margin)
        if window is None:
            return None
        images = (left, right, right_error)
        # One OpenCV thread beside the network's; both again once it is done (_sensed).
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        future = self._sensing.submit(self._sense, *images, window, self.estimator.window_points)
        return _Ahead(window, future, threads)

    def _sensed(self, ahead, start, trusted: bool, images):
        """The cloud ICP fits (sensed beside the network: the whole image, or a prior's window
        that holds the learned start's; else now, in the learned start's window) and where
        SGBM looked (None: the whole image)."""
        if ahead is not None and ahead.window is None:
            return ahead.future.result(), None
        wanted = self.estimator.search_window(start, trusted)
        if ahead is not None:
            sensed = ahead.future.result()
            cv2.setNumThreads(ahead.threads)
            if trusted and wanted is not None and ahead.window.holds(wanted):
                return sensed, ahead.window
        capped = trusted or self.search_when_flagged
        cap = self.estimator.window_points if capped else None
        return self._sense(*images, wanted, cap), wanted

    def _sense(self, left, right, right_error, window=None, max_points=None):
        began = time.perf_counter()
        # The pair comes as the network was trained on it, RGB; OpenCV's grey (what SGBM
        # matches, and what the batch pipeline reads from disk) weighs BGR. A grey window
        # gets the grey images at once (numpy's reversed-channel copy took 2.7 ms an image).
        code = cv2.COLOR_RGB2GRAY if window is not None and window.grey else cv2.COLOR_RGB2BGR
        left, right = (cv2.cvtColor(image, code) if image.ndim == 3 else image
                       for image in (left, right))  # fmt: skip
        try:
            sensed = self.estimator.sense(left, right, right_error, window, max_points)
        except NoReceiverError:
            sensed = None
        return _Sensed(sensed, 1e3 * (time.perf_counter() - began))


@dataclass(frozen=True)
class _Sensed:
    """A pair's sensed cloud (None: too thin to fit) and its milliseconds."""

    points: object | None  # classical.pipeline.SensedCloud
    ms: float


@dataclass(frozen=True)
class _Ahead:
    """Sensing begun beside the network: its window (None: the whole image) and the future
    of its ``_Sensed``."""

    window: object | None
    future: Future
    threads: int | None = None  # OpenCV's thread count to restore once the future is done

"""Learned start, classical finish: SGBM + ICP seeded by a learned model's estimate.

Classical stereo is centimetres off wherever its cloud is whole and metres off where it is
not (the boom hides the receiver, or SGBM finds nothing); a learned model is never that
precise and never that lost. So each pair runs ICP from its own translation search and from
the learned estimate, keeping the fit with the smaller residual; where the learned model
vouches for its estimate (does not flag it ``low_confidence``), ICP runs from it alone. Where
ICP flags itself (too few points, or a fit turned beyond the dataset's rotation noise) or has
no cloud at all, the learned estimate is the answer, with its σ; and so it is where the
learned model vouches for its estimate and ICP, refining from it, lands further away than
the learned σ allows (a cloud warped by a drifted rig fits well and wrongly). Given a trust
bound (``trust_bound``: the σ length of the model's own clean validation answers), an
estimate is vouched for only within it: shown what it was not trained on, a network vouches
for wrong answers, with longer σ. Which decided
is written per pair (``path``): ``classical`` (ICP from its own search),
``classical-from-learned`` (ICP from the learned start), ``learned`` (no usable ICP fit),
``learned-over-icp`` (a vouched-for estimate kept against ICP's) or, with the opt-in sparse
rule (``decide``'s ``sparse_within_sigmas``), ``sparse-from-learned``: ICP flagged itself only
for a thin cloud, refined from the learned start and stayed near it.

numpy only: the learned estimates come from a prediction file (any model's;
docs/reference/data-format.md), read by ``evaluation.predictions``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from stereo_lightning.dataset import DatasetError
from stereo_lightning.evaluation.predictions import flag_columns, read_predictions
from stereo_lightning.rotations import euler_to_matrix, matrix_to_euler

PATHS = (
    "classical",
    "classical-from-learned",
    "learned",
    "learned-over-icp",
    "sparse-from-learned",
)
# A vouched-for learned estimate is kept where ICP moves it by more than this many times its
# σ (the length of the per-axis σ). On make robustness's 100 test pairs of the fitted rig, with
# the key points' raw σ (docs/robustness.md): 5 left the clean rig's hybrid as it was and
# took the drifted rig's from 101 to 45 cm RMSE (27.6 to 19.7 told the true rig), where
# ICP's fit of a warped cloud had won by its own residual.
HOLD_SIGMAS = 5.0
# A classical fit's σ per axis: its trimmed ICP residual (the spread of the sensed surface
# about the model), never below this. Coarse by design; `evaluate` measures its coverage.
MIN_CLASSICAL_SIGMA_M = 0.02


@dataclass(frozen=True)
class Decision:
    position: np.ndarray  # (3,) m
    attitude_deg: np.ndarray  # (3,) roll, pitch, yaw
    sigma_m: np.ndarray  # (3,)
    path: str


class LearnedStarts:
    """A learned model's prediction file, by sample id: the start ICP also runs from and the
    answer where ICP cannot give one."""

    def __init__(self, path: Path, trust_sigma_m: float | None = None):
        found = read_predictions(path, "learned")
        self.path = Path(path)
        self.index = {int(s): i for i, s in enumerate(found.sample_ids.tolist())}
        self.position = found.predicted
        n = len(found.sample_ids)
        self.attitude = found.attitude_pred if found.attitude_pred is not None else np.zeros((n, 3))
        if found.sigma is None:
            # Without its own σ a learned file speaks for itself through its error: the RMS
            # per axis over its rows is what a user of it should expect.
            spread = np.sqrt(np.mean((found.predicted - found.true) ** 2, axis=0))
            self.sigma = np.broadcast_to(spread, (n, 3)).copy()
        else:
            self.sigma = found.sigma
        # A file that flags its own estimates (the key-point model's ``low_confidence``) is
        # trusted where it does not: ICP only refines there (ClassicalEstimator.estimate's
        # ``search``). A file without the flag is never trusted: ICP searches as well.
        if "low_confidence" in pq.read_schema(path).names:
            flags = flag_columns(path, ("low_confidence",))["low_confidence"].astype(bool)
            self.trusted = ~flags
        else:
            self.trusted = np.zeros(n, dtype=bool)
        # ``trust_sigma_m``: and only where its σ is no longer than this (``trust_bound``):
        # a network shown what it was not trained on vouches for wrong answers, with a
        # longer σ than its answers on clean data have.
        if trust_sigma_m is not None:
            self.trusted &= np.linalg.norm(self.sigma, axis=1) <= trust_sigma_m

    def check_covers(self, sample_ids) -> None:
        missing = [int(s) for s in sample_ids if int(s) not in self.index]
        if missing:
            raise DatasetError(
                f"--start-from {self.path}: no estimate for sample {missing[0]} "
                f"({len(missing)} of the split's pairs missing); predict the same split"
            )

    def start(self, sample_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(position, body → world rotation) for ICP."""
        i = self.index[int(sample_id)]
        return self.position[i], euler_to_matrix(self.attitude[i])

    def is_trusted(self, sample_id: int) -> bool:
        return bool(self.trusted[self.index[int(sample_id)]])

    def answer(self, sample_id: int) -> Decision:
        i = self.index[int(sample_id)]
        return Decision(self.position[i], self.attitude[i], self.sigma[i], "learned")


TRUST_QUANTILE = 0.95


def trust_bound(path: Path, split: str = "val", quantile: float = TRUST_QUANTILE) -> float | None:
    """The ‖σ‖ within which a learned file's vouched-for estimates on ``split`` (its clean
    validation rows) fall, at ``quantile``: the bound ``LearnedStarts`` may trust within.
    None where the file has no σ, no self-flags or no such rows."""
    names = pq.read_schema(path).names
    if "low_confidence" not in names or "sigma_x_m" not in names:
        return None
    columns = ["split", "low_confidence", "sigma_x_m", "sigma_y_m", "sigma_z_m"]
    table = pq.read_table(path, columns=columns).to_pydict()
    kept = (np.array(table["split"]) == split) & ~np.array(table["low_confidence"], dtype=bool)
    if not kept.any():
        return None
    sigma = np.stack([np.array(table[f"sigma_{a}_m"], dtype=float)[kept] for a in "xyz"], 1)
    return float(np.quantile(np.linalg.norm(sigma, axis=1), quantile))


def decide(
    estimate, learned: Decision, trusted: bool = False, sparse_within_sigmas: float | None = None
) -> Decision:
    """The hybrid's answer for one pair: ICP's fit unless it failed (``estimate`` None) or
    flagged itself, or unless the learned estimate is ``trusted`` (its model vouched for it)
    and ICP's fit lies beyond HOLD_SIGMAS of its σ; else the learned estimate.

    ``sparse_within_sigmas`` (opt-in): a fit flagged for its thin cloud alone (not turned),
    that refined the learned start (not its own search, which wanders on a few hundred
    points), answers where it lies within this many lengths of the learned σ of the start,
    with the learned σ (a few hundred points cannot vouch for their own residual)."""
    if estimate is None:
        return learned
    if estimate.low_confidence:
        if _sparse_refinement_holds(estimate, learned, sparse_within_sigmas):
            return Decision(estimate.position, matrix_to_euler(estimate.rotation),
                            learned.sigma_m, "sparse-from-learned")  # fmt: skip
        return learned
    if trusted and _departure_m(estimate, learned) > HOLD_SIGMAS * _sigma_length(learned):
        return replace(learned, path="learned-over-icp")
    sigma = np.full(3, max(float(estimate.icp.rms_m), MIN_CLASSICAL_SIGMA_M))
    path = "classical" if estimate.started_from == "search" else "classical-from-learned"
    return Decision(estimate.position, matrix_to_euler(estimate.rotation), sigma, path)


def _sparse_refinement_holds(estimate, learned: Decision, within_sigmas: float | None) -> bool:
    if within_sigmas is None or estimate.turned:
        return False
    if estimate.started_from != "learned":
        return False
    # A σ that is not a number bounds nothing: the flagged fit is not taken on its word.
    return bool(_departure_m(estimate, learned) <= within_sigmas * _sigma_length(learned))


def _departure_m(estimate, learned: Decision) -> float:
    return float(np.linalg.norm(np.asarray(estimate.position) - learned.position))


def _sigma_length(learned: Decision) -> float:
    return float(np.linalg.norm(learned.sigma_m))

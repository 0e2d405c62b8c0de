"""classical.hybrid.decide: which of ICP's fit and the learned estimate answers one pair."""

from types import SimpleNamespace

import numpy as np
import pytest

from stereo_lightning.classical.hybrid import HOLD_SIGMAS, PATHS, Decision, decide

LEARNED = Decision(np.array([15.0, 1.0, -0.5]), np.array([1.0, 2.0, 3.0]),
                   np.array([0.04, 0.03, 0.03]), "learned")  # fmt: skip
REACH_M = HOLD_SIGMAS * float(np.linalg.norm(LEARNED.sigma_m))  # 0.29 m


def icp_fit(offset_m, started_from="learned", low_confidence=False, rms_m=0.01, turned=False):
    return SimpleNamespace(
        position=LEARNED.position + np.asarray(offset_m), rotation=np.eye(3),
        low_confidence=low_confidence, started_from=started_from,
        icp=SimpleNamespace(rms_m=rms_m), turned=turned,
    )  # fmt: skip


def test_icp_refining_a_vouched_for_estimate_within_its_sigma_answers():
    found = decide(icp_fit([0.8 * REACH_M, 0, 0]), LEARNED, trusted=True)
    assert found.path == "classical-from-learned" and found.path in PATHS
    assert found.position[0] == pytest.approx(LEARNED.position[0] + 0.8 * REACH_M)
    assert np.allclose(found.sigma_m, 0.02)  # its residual, never below 2 cm


def test_a_vouched_for_estimate_is_kept_where_icp_lands_beyond_its_sigma():
    """A cloud warped by a drifted rig fits well and wrongly: the key points hold."""
    found = decide(icp_fit([0, 1.2 * REACH_M, 0], rms_m=0.005), LEARNED, trusted=True)
    assert found.path == "learned-over-icp" and found.path in PATHS
    assert np.array_equal(found.position, LEARNED.position)
    assert np.array_equal(found.sigma_m, LEARNED.sigma_m)
    assert np.array_equal(found.attitude_deg, LEARNED.attitude_deg)


def test_an_estimate_not_vouched_for_never_overrules_icp_however_far():
    found = decide(icp_fit([3.0, 0, 0], started_from="search"), LEARNED, trusted=False)
    assert found.path == "classical"
    assert found.position[0] == pytest.approx(LEARNED.position[0] + 3.0)


@pytest.mark.parametrize("trusted", [False, True])
def test_no_fit_or_a_flagged_fit_gives_the_learned_answer(trusted):
    assert decide(None, LEARNED, trusted) is LEARNED
    assert decide(icp_fit([0.01, 0, 0], low_confidence=True), LEARNED, trusted) is LEARNED


def test_a_learned_sigma_that_is_not_a_number_holds_nothing():
    unknown = Decision(LEARNED.position, LEARNED.attitude_deg, np.full(3, np.nan), "learned")
    assert decide(icp_fit([5.0, 0, 0]), unknown, trusted=True).path == "classical-from-learned"


SPARSE = 3.0  # the opt-in rule's bound, in lengths of the learned σ
SPARSE_REACH_M = SPARSE * float(np.linalg.norm(LEARNED.sigma_m))


@pytest.mark.parametrize("trusted", [False, True])
def test_a_thin_clouds_refinement_near_the_learned_start_answers_under_the_sparse_rule(trusted):
    thin = icp_fit([0.9 * SPARSE_REACH_M, 0, 0], low_confidence=True)
    found = decide(thin, LEARNED, trusted, sparse_within_sigmas=SPARSE)
    assert found.path == "sparse-from-learned" and found.path in PATHS
    assert found.position[0] == pytest.approx(LEARNED.position[0] + 0.9 * SPARSE_REACH_M)
    assert np.array_equal(found.sigma_m, LEARNED.sigma_m)  # not the thin cloud's residual
    assert decide(thin, LEARNED, trusted) is LEARNED  # the rule is opt-in


@pytest.mark.parametrize(
    "why",
    [
        dict(offset_m=[0, 0, 1.1 * SPARSE_REACH_M]),  # wandered beyond the bound
        dict(offset_m=[0.01, 0, 0], turned=True),  # flagged for its turn, not its cloud
        dict(offset_m=[0.01, 0, 0], started_from="search"),  # its own search, not the start
    ],
)
def test_the_sparse_rule_leaves_the_learned_answer_where_the_flagged_fit_is_not_a_refinement(why):
    fit = icp_fit(low_confidence=True, **why)
    assert decide(fit, LEARNED, True, sparse_within_sigmas=SPARSE) is LEARNED


def test_the_sparse_rule_takes_nothing_on_a_learned_sigma_that_is_not_a_number():
    unknown = Decision(LEARNED.position, LEARNED.attitude_deg, np.full(3, np.nan), "learned")
    fit = icp_fit([0.01, 0, 0], low_confidence=True)
    assert decide(fit, unknown, True, sparse_within_sigmas=SPARSE) is unknown

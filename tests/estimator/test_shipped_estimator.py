"""The shipped estimator's figures on a pair set rendered here with a seed of its own, so a
change to the studio, the rig, the estimator or the weights that breaks it fails: the median
position error of 40 fresh pairs of the medium rules within 10 cm with the SGBM + ICP finish,
20 cm with the key points alone (docs/user-guide.md, "The estimator"; MODEL_CARD.md beside
the weights)."""

import os
import random
import subprocess
import sys

import numpy as np
import pytest

from stereo_lightning.dataset import Dataset
from stereo_lightning.estimator.estimator import SHIPPED_WEIGHTS
from stereo_lightning.evaluation.predictions import read_predictions
from tests.helpers import REPO

MEDIUM_RULES = REPO / "configs" / "render" / "cnn-12-20-bg-rot-boom-medium.yaml"
PAIRS = 40
MEDIAN_LIMIT_M = {"sgbm-icp": 0.10, "none": 0.20}

pytestmark = pytest.mark.skipif(
    not SHIPPED_WEIGHTS.is_file(), reason=f"no shipped weights at {SHIPPED_WEIGHTS} yet"
)


@pytest.fixture(scope="module")
def fresh_pairs(tmp_path_factory):
    """40 pairs of the medium rules at a seed drawn for this run (never the configs' own)."""
    seed = int(os.environ.get("SHIPPED_TEST_SEED") or random.SystemRandom().randrange(10**6, 10**9))
    out = tmp_path_factory.mktemp("fresh") / "pairs"
    command = [sys.executable, str(REPO / "blender" / "render_sequences.py"),
               "--config", str(MEDIUM_RULES), "--out", str(out),
               "--count", str(PAIRS), "--seed", str(seed)]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True, timeout=300)
    return out, seed


def median_error(data, predictions) -> float:
    """Against the manifest's own truth, not the file's copy of it."""
    found = read_predictions(predictions, "shipped")
    table = Dataset(data).manifest(["sample_id", "x", "y", "z"]).to_pylist()
    truth = {r["sample_id"]: [r["x"], r["y"], r["z"]] for r in table}
    assert sorted(truth) == sorted(found.sample_ids.tolist())  # every pair answered
    expected = np.array([truth[i] for i in found.sample_ids])
    return float(np.median(np.linalg.norm(found.predicted - expected, axis=1)))


@pytest.mark.parametrize("finish", ["sgbm-icp", "none"])
def test_the_shipped_estimator_meets_its_figures_on_pairs_it_never_saw(
    fresh_pairs, finish, tmp_path
):
    data, seed = fresh_pairs
    out = tmp_path / f"{finish}.parquet"
    command = [sys.executable, "-m", "stereo_lightning.estimator", "--data", str(data),
               "--split", "all", "--out", str(out), "--finish", finish]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True, timeout=300, cwd=REPO)
    median = median_error(data, out)
    assert median <= MEDIAN_LIMIT_M[finish], (
        f"median {100 * median:.1f} cm over {PAIRS} pairs at seed {seed} (rerun with "
        f"SHIPPED_TEST_SEED={seed})"
    )

"""The classical baseline on pairs the studio renders (Workbench, 320×180, the procedural A-10).

Slow: it renders through Blender in a subprocess. The tolerance is measured, not hoped for:
on 40 pairs of cnn-12-20-bg-rot-small (17–20 m mostly) the baseline's median error was 12 cm
and its RMSE 23 cm, with single misfits near 1 m where only the fuselage and tails gave
matches (plain grey wings against the ground give SGBM nothing). At 320 px one pixel of
disparity is 0.9–1.1 m of depth at 17–19 m, where these three fixed-seed pairs lie (measured
errors 0.14, 0.28 and 0.42 m, RMSE 0.30 m, with the old 5-px SGBM block; 0.23, 0.14 and 0.18 m,
RMSE 0.18 m, with the 3-px block and the accelerated ICP; 0.22, 0.13 and 0.16 m, RMSE 0.17 m,
with the grid of translation-only starts, the 2000-point cloud and the attitude fixed, this
set having no rotation noise): 0.35 m per pair and an RMSE under
0.25 m leave room for another OpenCV build, and fail both the old error level and a fit in a
wrong basin (0.5–2 m).
"""

import numpy as np
import pytest

from stereo_lightning.classical.cli import build_estimator
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.manifest import read_manifest
from tests.helpers import run_python

PER_PAIR_TOLERANCE_M = 0.35
RMSE_TOLERANCE_M = 0.25


@pytest.mark.slow
def test_the_baseline_recovers_rendered_positions(tmp_path):
    import cv2

    root = tmp_path / "bg"
    result = run_python(
        [
            "blender/render_sequences.py",
            "--config",
            "configs/render/cnn-12-20-bg-small.yaml",
            "--out",
            str(root),
            "--count",
            "3",
        ]
    )
    assert result.returncode == 0, result.stderr[-2000:]
    table = read_manifest(root)
    estimator, masked = build_estimator(root, Dataset(root).card(), table.column("x").to_numpy())
    assert not masked  # no boom in this dataset
    assert (root / "receiver_points.npy").is_file()  # written for the dataset on first use
    errors = []
    for row in table.to_pylist():
        left = cv2.imread(str(root / row["left_path"]))
        right = cv2.imread(str(root / row["right_path"]))
        estimate = estimator.estimate(left, right)
        errors.append(np.linalg.norm(estimate.position - [row["x"], row["y"], row["z"]]))
    assert max(errors) < PER_PAIR_TOLERANCE_M, errors
    assert np.sqrt(np.mean(np.square(errors))) < RMSE_TOLERANCE_M, errors

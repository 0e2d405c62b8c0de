"""scripts/keypoint_consensus_sweep.py: the figures of each fit, and its refusals."""

import numpy as np
import pytest

from tests.helpers import load_script

sweep = load_script("scripts/keypoint_consensus_sweep.py")


def _rows(count):
    return [{"x": 16.0, "y": 0.0, "z": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0}] * count


def test_the_figures_count_gross_errors_apart_from_the_flagged_ones_and_per_family():
    found = {
        "position": np.array([[16.1, 0, 0], [16.0, 0.2, 0], [19.0, 0, 0], [16.0, 0, 5.0]]),
        "attitude": np.array([[0, 0, 10.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]),
        "low_confidence": np.array([False, False, True, False]),
    }
    result = sweep.scores(found, _rows(4), ["a10", "a10", "fighter", "fighter"])
    assert result["gross"] == 2 and result["gross_unflagged"] == 1 and result["flagged"] == 1
    assert result["median_m"] == pytest.approx((0.2 + 3.0) / 2)
    assert result["attitude_rmse_deg"] == pytest.approx(np.sqrt(100 / 4))
    assert result["families"]["a10"] == pytest.approx((np.sqrt((0.01 + 0.04) / 2), 0.15))
    text = sweep.line("consensus at 3 σ", result)
    assert "> 2 m 2 (1 not flagged), flagged 1" in text and "fighter 412.3 / 400.0" in text
    assert "families" not in sweep.scores(found, _rows(4), None)


def test_a_missing_checkpoint_or_a_threshold_of_zero_is_one_line(tmp_path, capsys):
    args = ["--ckpt", str(tmp_path / "none.ckpt"), "--data", str(tmp_path)]
    assert sweep.main(args) == 2
    assert "no such checkpoint" in capsys.readouterr().err
    (tmp_path / "none.ckpt").write_bytes(b"x")
    assert sweep.main([*args, "--sigmas", "0"]) == 2
    assert "every threshold must be above 0" in capsys.readouterr().err

"""scripts/keypoint_hidden_errors.py: errors grouped by the hidden mark, and its refusals."""

import numpy as np

from stereo_lightning.testing import write_fake_dataset
from tests.helpers import load_script

hidden_errors = load_script("scripts/keypoint_hidden_errors.py")


def test_the_seen_and_the_hidden_landmarks_are_scored_apart():
    errors = np.array([[0.5, 0.7, 5.0, 1.0]])
    seen = np.array([[True, True, True, False]])  # the last is outside the image
    hidden = np.array([[False, False, True, True]])
    confidence, sigma = np.full((1, 4), 0.9), np.array([[2.0, 2.0, 6.0, 1.0]])
    seen_line, hidden_line = hidden_errors.group_lines(errors, confidence, sigma, seen, hidden)
    assert seen_line.startswith("seen: 2 landmarks; error median 0.60 px")
    assert "0.0 % beyond 3 px" in seen_line
    assert hidden_line.startswith("hidden: 1 landmarks; error median 5.00 px")
    assert "100.0 % beyond 3 px" in hidden_line and "σ median 6.00 px" in hidden_line


def test_a_set_without_a_depth_pass_or_a_missing_checkpoint_is_one_line(tmp_path, capsys):
    data = write_fake_dataset(tmp_path / "data", name="fake-hidden", size=(64, 36))
    ckpt = tmp_path / "none.ckpt"
    assert hidden_errors.main(["--ckpt", str(ckpt), "--data", str(data)]) == 2
    assert "no such checkpoint" in capsys.readouterr().err
    ckpt.write_bytes(b"x")
    assert hidden_errors.main(["--ckpt", str(ckpt), "--data", str(data)]) == 2
    assert "no depth pass" in capsys.readouterr().err

"""`make compare` (stereo_lightning/pipelines/compare.py): checkpoints and SGBM + ICP, one
report; bad input in one line."""

import json

import pytest

from stereo_lightning.pipelines.compare import main as compare_main
from stereo_lightning.testing import write_fake_dataset
from tests.tiny_fit import fit_tiny_cnn

SMALL = (64, 36)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("compare")
    data = write_fake_dataset(base / "pairs", name="pairs", size=SMALL)
    return fit_tiny_cnn(base, data)


def test_every_checkpoint_and_sgbm_are_scored_in_one_report(tiny_run, capsys):
    out = tiny_run["base"] / "report"
    args = ["--data", str(tiny_run["data"]), "--ckpts", str(tiny_run["ckpt"]), "--out", str(out)]
    assert compare_main(args) == 0
    assert f"report: {out / 'report.md'}" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    labels = [model["label"] for model in report["models"]]
    assert labels[-1] == "SGBM + ICP" and labels[0].endswith("/version_0")
    assert all(model["overall"]["count"] == 4 for model in report["models"])  # 4 test pairs


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--split", "holdout"], "split 'holdout' is empty or absent"),
        (["--ckpts", "nowhere.ckpt"], "nowhere.ckpt does not exist"),
    ],
)
def test_bad_input_is_one_line_before_anything_runs(tiny_run, tmp_path, capsys, extra, message):
    code = compare_main(["--data", str(tiny_run["data"]), "--out", str(tmp_path / "r"), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "\n" not in err
    assert not (tmp_path / "r").exists()

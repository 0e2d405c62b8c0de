"""make demo-seeds: the demo's learned rows per training seed and their spread."""

import pytest

from stereo_lightning.pipelines import demo_seeds


def row(seed, cnn, last, lstm, r2):
    found = {"seed": seed}
    for key, rmse in (("cnn", cnn), ("cnn_last_frame", last), ("cnn_lstm", lstm)):
        found[key] = {"rmse_m": rmse, "r2": r2 if key == "cnn_lstm" else 0.7, "count": 12}
    found["earns_its_frames"] = lstm < last and r2 > 0
    found["beat_the_mean"] = r2 > 0
    return found


def test_the_report_gives_each_seed_the_range_and_how_often_the_cnn_lstm_earned_its_frames():
    rows = [row(0, 2.3, 3.0, 2.5, 0.4), row(1, 2.6, 2.8, 3.1, 0.3), row(2, 2.4, 3.2, 2.9, -0.1)]
    text = demo_seeds.format_report(rows, (10, 8))
    assert "| 0 | 230.0 (R² 0.70) | 300.0 (R² 0.70) | 250.0 (R² 0.40) | yes | yes |" in text
    assert "| 1 | 260.0 (R² 0.70) | 280.0 (R² 0.70) | 310.0 (R² 0.30) | yes | no |" in text
    assert "| 2 | 240.0 (R² 0.70) | 320.0 (R² 0.70) | 290.0 (R² -0.10) | no | no |" in text
    assert "CNN-LSTM Transfer-train 250.0–310.0 cm" in text
    assert "the split's own mean) in 2 of 3" in text
    assert "on the same last frames, in 1 of 3" in text


@pytest.mark.parametrize("bad", ["", "0,x", "1,1", "-1"])
def test_bad_seed_lists_are_one_line(bad, capsys):
    with pytest.raises(SystemExit) as stop:
        demo_seeds.main(["--seeds", bad])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) <= 2 and "--seeds" in err[-1]

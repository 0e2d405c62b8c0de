"""make curve: five sizes, two seeds at the smallest, intervals over test pairs and seeds."""

import numpy as np

from stereo_lightning.evaluation.bootstrap import curve_interval, seeded_curve_interval
from stereo_lightning.pipelines.curve import (
    FRACTIONS,
    benchmark_records,
    fit_name,
    format_report,
    seeds_for,
)


def _errors(rmse_m: float, rng) -> np.ndarray:
    """300 test pairs' error distances whose RMSE is about ``rmse_m``."""
    return np.linalg.norm(rng.normal(0, rmse_m / np.sqrt(3), (300, 3)), axis=1)


def test_the_seeds_widen_the_exponents_interval_around_the_true_power_law():
    rng = np.random.default_rng(0)
    sizes = [200, 400, 800, 1600, 3200]
    truth = [1.0 * (n / 200) ** -0.5 for n in sizes]  # RMSE ∝ n^-0.5
    one = [_errors(r, rng) for r in truth]
    # A second seed 20 % off at the three smallest sizes: the fit's own spread.
    two = [[d, d * (1.2 if i < 3 else 1.0)] for i, d in enumerate(one)]
    plain = curve_interval(sizes, one, 0.0836, draws=400)
    seeded = seeded_curve_interval(sizes, two, 0.0836, draws=400)
    assert plain["exponent"][0] < -0.5 < plain["exponent"][1]
    width = {
        k: v["exponent"][1] - v["exponent"][0] for k, v in (("plain", plain), ("seeded", seeded))
    }
    assert width["seeded"] > width["plain"]


def test_the_plan_shares_the_gaps_fits_and_the_report_says_where_a_cap_bound():
    assert fit_name(0.25, 0) == "fitted-rig-mirror-train0.2500"  # make gap's own run
    assert fit_name(0.0625, 1) == "fitted-rig-mirror-train0.0625-seed1"
    assert [len(seeds_for(f)) for f in FRACTIONS] == [2, 2, 2, 1, 1]
    rows = [{"fraction": f, "seed": 0, "pairs": int(3251 * f), "rmse_m": 1.0 * f**-0.4,
             "median_m": 0.7, "best_epoch": 39 if f == 1.0 else 12, "epochs_cap": 40}
            for f in FRACTIONS]  # fmt: skip
    result = {"data": "pairs", "train_pairs": 3251, "rows": rows, "exponent": -0.4,
              "prefactor_m": 30.0, "size_at_target": 2.0e7,
              "interval": {"exponent": [-0.5, -0.3], "size_at_target": [1e6, 1e9]}}  # fmt: skip
    text = format_report(result)
    assert "| 3,251 | 0 | 100.0 | 70.0 | 39 (the cap bound) | 40 |" in text
    assert "n^**-0.40** [-0.50, -0.30]" in text and "20,000,000 training pairs" in text
    assert "The CNN-LSTM's three sizes are not fitted yet" in text
    names = {r["name"] for r in benchmark_records(result, "32-true")}
    assert {
        "reproduce_learning_curve_exponent_low",
        "reproduce_thesis_size_pairs_needed_high",
    } <= names


def test_the_cnn_lstms_sizes_have_their_section_figure_panel_and_records(tmp_path):
    from PIL import Image

    from stereo_lightning.pipelines.curve import LSTM_FRACTIONS, plot

    rows = [{"fraction": f, "seed": 0, "pairs": int(3251 * f), "rmse_m": 1.0 * f**-0.4,
             "median_m": 0.7, "best_epoch": 12, "epochs_cap": 40} for f in FRACTIONS]  # fmt: skip
    lstm_rows = [{"fraction": f, "seed": 0, "pairs": int(1147 * f), "rmse_m": 0.5 * f**-0.3,
                  "rmse_interval_m": [0.4 * f**-0.3, 0.6 * f**-0.3], "median_m": 0.3,
                  "best_epoch": 29 if f == 1.0 else 9, "epochs_cap": 30}
                 for f in LSTM_FRACTIONS]  # fmt: skip
    curve = {"exponent": -0.3, "prefactor_m": 4.0, "size_at_target": 5.0e6,
             "interval": {"exponent": [-0.4, -0.2], "size_at_target": [1e5, 1e9]},
             "pooled": {"target_m": 0.0248, "size_at_target": 8.0e5,
                        "interval": [2e4, 3e7]}}  # fmt: skip
    result = {"data": "pairs", "train_pairs": 3251, "rows": rows, "exponent": -0.4,
              "prefactor_m": 30.0, "size_at_target": 2.0e7,
              "points": [(r["pairs"], r["rmse_m"]) for r in rows],
              "interval": {"exponent": [-0.5, -0.3], "size_at_target": [1e6, 1e9]},
              "pooled": {"target_m": 0.1448, "size_at_target": 123_000.0,
                         "interval": [80_000.0, 200_000.0]},
              "cnn_lstm": {"data": "seqs", "train_sequences": 1147, "rows": lstm_rows,
                           "points": [(r["pairs"], r["rmse_m"]) for r in lstm_rows],
                           **curve}}  # fmt: skip
    text = format_report(result)
    section = text.split("## The CNN-LSTM at three sizes")[1]
    assert "| 1,147 | 0 | 50.0 | 30.0 | 29 (the cap bound) | 30 |" in section
    assert "1.43 cm at 5,000,000 training sequences" in section and "11,952" in section
    records = {r["name"]: r["value"] for r in benchmark_records(result, "32-true")}
    assert records["curve_cnn_lstm_whole_split_test_rmse_m"] == 0.5
    assert records["curve_cnn_lstm_whole_split_test_rmse_high_m"] == 0.6
    assert records["curve_cnn_lstm_exponent_low"] == -0.4
    assert records["reproduce_thesis_size_pairs_needed_pooled"] == 123_000.0
    assert records["reproduce_thesis_size_pairs_needed_pooled_high"] == 200_000.0
    assert records["curve_cnn_lstm_thesis_size_sequences_needed_pooled_low"] == 2e4
    assert records["curve_cnn_lstm_thesis_size_sequences_needed"] == 5.0e6
    assert "14.48 cm of Euclidean error: reached at 123,000 training pairs" in text
    assert "4.1× the thesis's 30,338" in text
    plot(result, tmp_path / "curve.png")
    width, height = Image.open(tmp_path / "curve.png").size
    assert width > 1.8 * height  # two panels side by side


def test_the_cnns_curve_is_reported_before_the_cnn_lstms_fits_begin(tmp_path, monkeypatch):
    """The CNN-LSTM's sizes take sessions: the CNN's report, figure and records land first,
    and are written again with the CNN-LSTM's section once it is fitted."""
    import json

    from stereo_lightning.pipelines import curve

    rows = [{"fraction": f, "seed": 0, "pairs": int(3251 * f), "rmse_m": 1.0 * f**-0.4,
             "median_m": 0.7, "best_epoch": 12, "epochs_cap": 100} for f in FRACTIONS]  # fmt: skip
    result = {"data": "pairs", "train_pairs": 3251, "rows": rows, "exponent": -0.4,
              "prefactor_m": 30.0, "size_at_target": 2.0e7,
              "points": [(r["pairs"], r["rmse_m"]) for r in rows],
              "interval": {"exponent": [-0.5, -0.3], "size_at_target": [1e6, 1e9]}}  # fmt: skip
    out, bench = tmp_path / "report", tmp_path / "benchmarks.json"
    seen = {}

    def lstm_curve(s):
        seen["report"] = (out / "report.md").read_text()
        seen["records"] = {r["name"] for r in json.loads(bench.read_text())}
        raise KeyboardInterrupt  # the session ends during the CNN-LSTM's fits

    monkeypatch.setattr(curve, "run_curve", lambda s: dict(result))
    monkeypatch.setattr(curve, "run_lstm_curve", lstm_curve)
    monkeypatch.setattr(curve, "run_summary", lambda run_dir: {"precision": "bf16-mixed"})
    try:
        curve.main(["--out", str(out), "--runs", str(tmp_path / "runs"), "--bench-out", str(bench)])
    except KeyboardInterrupt:
        pass
    assert "n^**-0.40**" in seen["report"] and "not fitted yet" in seen["report"]
    assert "reproduce_learning_curve_exponent" in seen["records"]
    assert (out / "learning_curve.png").is_file()

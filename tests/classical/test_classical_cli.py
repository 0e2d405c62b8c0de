"""``python -m stereo_lightning.classical``: the predictions file, latency records, refusals."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.classical.cli import main, read_image
from stereo_lightning.classical.hybrid import PATHS
from stereo_lightning.dataset import DatasetError
from stereo_lightning.dataset.manifest import CARD_NAME, read_manifest
from stereo_lightning.evaluation.predictions import REQUIRED_COLUMNS
from stereo_lightning.studio.model_cloud import NPY_NAME, PLY_NAME
from stereo_lightning.testing import record_frames, write_card_only, write_fake_dataset


@pytest.fixture
def dataset(tmp_path):
    return write_fake_dataset(
        tmp_path / "data", name="fake-classical", size=(64, 36), attitude_noise_deg=3.0
    )


def test_writes_predictions_in_the_training_schema_with_latencies(dataset, tmp_path):
    out = tmp_path / "classical.parquet"
    bench = tmp_path / "benchmarks.json"
    args = ["--data", str(dataset), "--split", "test", "--out", str(out), "--bench-out", str(bench)]
    assert main(args) == 0
    table = pq.read_table(out)
    assert set(REQUIRED_COLUMNS) <= set(table.column_names)
    assert {"latency_ms", "sgbm_ms", "icp_ms", "sensed_points", "failed"} <= set(table.column_names)
    manifest = read_manifest(dataset)
    test_ids = [r["sample_id"] for r in manifest.to_pylist() if r["split"] == "test"]
    assert table.column("sample_id").to_pylist() == test_ids
    assert set(table.column("split").to_pylist()) == {"test"}
    predicted = np.stack([table.column(c).to_numpy() for c in ("x_pred", "y_pred", "z_pred")])
    assert np.all(np.isfinite(predicted))  # failed pairs get the range's centre, not NaN
    # The procedural receiver's cloud is sampled once and kept with the dataset.
    assert (dataset / NPY_NAME).is_file() and (dataset / PLY_NAME).is_file()
    records = json.loads(out.with_suffix(".latency.json").read_text())
    names = {r["name"] for r in records}
    assert "classical_total_median_ms_fake-classical_64x36" in names
    assert {r["name"] for r in json.loads(bench.read_text())} == names


def test_a_pair_with_nothing_to_fit_is_failed_and_predicted_at_the_range_centre(dataset, tmp_path):
    import cv2

    rows = read_manifest(dataset).to_pylist()
    first = next(r for r in rows if r["split"] == "test")
    for key in ("left_path", "right_path"):
        cv2.imwrite(str(dataset / first[key]), np.full((36, 64, 3), 90, dtype=np.uint8))
    record_frames(dataset)
    out = tmp_path / "classical.parquet"
    assert main(["--data", str(dataset), "--out", str(out)]) == 0
    table = pq.read_table(out).to_pylist()
    failed = [r for r in table if r["failed"]]
    assert [r["sample_id"] for r in failed] == [first["sample_id"]]
    assert failed[0]["low_confidence"]  # a failed pair is never a confident one
    xs = [r["x"] for r in rows]
    assert failed[0]["x_pred"] == pytest.approx((min(xs) + max(xs)) / 2)
    assert (failed[0]["y_pred"], failed[0]["z_pred"]) == (0.0, 0.0)
    # ... and the nominal attitude, beside the true one from the manifest.
    assert (failed[0]["roll_pred"], failed[0]["pitch_pred"], failed[0]["yaw_pred"]) == (0, 0, 0)
    assert failed[0]["yaw_true"] == pytest.approx(first["yaw"])
    assert failed[0]["sgbm_ms"] > 0 and failed[0]["icp_ms"] == 0.0  # its time still counts


def test_refuses_to_overwrite_and_a_card_without_a_rig(dataset, tmp_path, capsys):
    out = tmp_path / "classical.parquet"
    out.write_bytes(b"keep me")
    assert main(["--data", str(dataset), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == b"keep me"
    card = json.loads((dataset / CARD_NAME).read_text())
    del card["camera"]
    write_card_only(dataset, card)
    fresh = tmp_path / "fresh.parquet"
    assert main(["--data", str(dataset), "--out", str(fresh)]) == 2
    err = capsys.readouterr().err
    assert "camera rig" in err and err.count("\n") == 1
    assert not fresh.exists()


def test_refuses_a_missing_image(dataset, tmp_path, capsys):
    first = next(r for r in read_manifest(dataset).to_pylist() if r["split"] == "test")
    (dataset / first["left_path"]).unlink()
    out = tmp_path / "classical.parquet"
    assert main(["--data", str(dataset), "--out", str(out)]) == 2
    assert "image missing or unreadable" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("kept", ["half", "all but the last 40 bytes"])
def test_a_truncated_image_is_one_line_and_libpng_says_nothing(dataset, tmp_path, capfd, kept):
    first = next(r for r in read_manifest(dataset).to_pylist() if r["split"] == "test")
    image = dataset / first["left_path"]
    whole = image.read_bytes()
    image.write_bytes(whole[: len(whole) // 2] if kept == "half" else whole[:-40])
    out = tmp_path / "classical.parquet"
    capfd.readouterr()
    assert main(["--data", str(dataset), "--out", str(out)]) == 2
    said = capfd.readouterr().err.strip().splitlines()  # the process's stderr: libpng's too
    # A dataset's image is checked against its frame record before it is decoded.
    assert len(said) == 1 and "not the file the render wrote" in said[0], said
    assert first["left_path"] in said[0] and not out.exists()
    # One a user names (estimate --left) has no record: its PNG is checked whole instead.
    (tmp_path / "cut.png").write_bytes(image.read_bytes())
    with pytest.raises(DatasetError, match="PNG cut short"):
        read_image(tmp_path / "cut.png")
    assert capfd.readouterr().err == ""  # libpng said nothing
    image.write_bytes(whole)
    assert main(["--data", str(dataset), "--out", str(out)]) == 0  # the retry works


def test_the_rotation_limit_follows_the_cards_rotation_noise(dataset):
    from stereo_lightning.classical.cli import build_estimator

    card = json.loads((dataset / CARD_NAME).read_text())
    xs = read_manifest(dataset).column("x").to_numpy()
    card.setdefault("config", {}).setdefault("sampling", {})["rotation_noise_deg"] = 5.0
    estimator, _ = build_estimator(dataset, card, xs)
    assert estimator.max_rotation_deg == pytest.approx(np.sqrt(3) * 5.0 + 3.0)
    card["config"]["sampling"]["rotation_noise_deg"] = 0.0
    estimator, _ = build_estimator(dataset, card, xs)
    assert estimator.max_rotation_deg == 0.0  # no noise: the attitude is fixed


def _learned_file(dataset, path, offset=(0.0, 0.0, 0.0), drop=None, sigma=0.5, flags=None):
    """A learned model's predictions of the test split: the truth moved by ``offset``; with
    ``flags`` (a value per row, or one for all), its own ``low_confidence``."""
    from stereo_lightning.evaluation.predictions import predictions_table

    rows = [r for r in read_manifest(dataset).to_pylist() if r["split"] == "test"]
    rows = [r for r in rows if r["sample_id"] != drop]
    true = np.array([[r["x"], r["y"], r["z"]] for r in rows])
    attitude = {f"{a}_pred": np.array([r[a] for r in rows]) for a in ("roll", "pitch", "yaw")}
    sigmas = {f"sigma_{a}_m": np.full(len(rows), sigma) for a in "xyz"}
    extra = {**attitude, **sigmas}
    if flags is not None:
        extra["low_confidence"] = np.broadcast_to(np.asarray(flags, dtype=bool), len(rows))
    table = predictions_table([r["sample_id"] for r in rows], true + offset, true, "test",
                              extra=extra)  # fmt: skip
    pq.write_table(table, path)
    return path


def test_the_hybrid_answers_with_the_learned_estimate_where_icp_fails(dataset, tmp_path):
    import cv2

    rows = read_manifest(dataset).to_pylist()
    first = next(r for r in rows if r["split"] == "test")
    for key in ("left_path", "right_path"):  # nothing to see: ICP has no cloud
        cv2.imwrite(str(dataset / first[key]), np.full((36, 64, 3), 90, dtype=np.uint8))
    record_frames(dataset)
    learned = _learned_file(dataset, tmp_path / "learned.parquet", offset=(0.3, 0.0, 0.0))
    out = tmp_path / "hybrid.parquet"
    assert main(["--data", str(dataset), "--out", str(out), "--start-from", str(learned)]) == 0
    table = {r["sample_id"]: r for r in pq.read_table(out).to_pylist()}
    failed = table[first["sample_id"]]
    assert failed["failed"] and failed["path"] == "learned"
    assert failed["x_pred"] == pytest.approx(first["x"] + 0.3)
    assert failed["yaw_pred"] == pytest.approx(first["yaw"]) and failed["sigma_x_m"] == 0.5
    for row in table.values():  # every pair says which path decided it, with a σ
        assert row["path"] in PATHS
        assert row["path"] != "learned" or row["low_confidence"]
        assert row["sigma_y_m"] > 0


def test_the_hybrid_refuses_a_learned_file_that_misses_a_pair(dataset, tmp_path, capsys):
    drop = next(r for r in read_manifest(dataset).to_pylist() if r["split"] == "test")
    learned = _learned_file(dataset, tmp_path / "l.parquet", drop=drop["sample_id"])
    out = tmp_path / "hybrid.parquet"
    assert main(["--data", str(dataset), "--out", str(out), "--start-from", str(learned)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --start-from") and f"sample {drop['sample_id']}" in err
    assert "\n" not in err and not out.exists()


@pytest.fixture
def searches_asked(monkeypatch) -> list[bool]:
    """The ``search`` argument of every ClassicalEstimator.estimate call, in order."""
    from stereo_lightning.classical.pipeline import ClassicalEstimator

    asked = []
    real = ClassicalEstimator.estimate

    def spy(self, *args, search=True, **kwargs):
        asked.append(search)
        return real(self, *args, search=search, **kwargs)

    monkeypatch.setattr(ClassicalEstimator, "estimate", spy)
    return asked


def test_the_hybrid_searches_only_where_the_learned_file_flags_itself(
    dataset, tmp_path, searches_asked
):
    """A file with ``low_confidence`` is trusted where it is False (ICP refines it alone) and
    searched where it is True; a file without the column is searched everywhere."""
    from stereo_lightning.classical.hybrid import LearnedStarts

    test_ids = [r["sample_id"] for r in read_manifest(dataset).to_pylist() if r["split"] == "test"]
    flags = np.arange(len(test_ids)) % 2 == 1
    flagged = _learned_file(dataset, tmp_path / "flagged.parquet", flags=flags)
    plain = _learned_file(dataset, tmp_path / "plain.parquet")
    starts = LearnedStarts(flagged)
    assert [starts.is_trusted(i) for i in test_ids] == list(~flags)
    assert not any(LearnedStarts(plain).is_trusted(i) for i in test_ids)

    asked = searches_asked
    out = tmp_path / "hybrid.parquet"
    assert main(["--data", str(dataset), "--out", str(out), "--start-from", str(flagged)]) == 0
    order = [r["sample_id"] for r in read_manifest(dataset).to_pylist() if r["split"] == "test"]
    assert asked == [bool(flags[test_ids.index(i)]) for i in order]


def test_several_splits_joined_by_commas_are_run_and_a_bad_name_is_one_line(
    dataset, tmp_path, capsys
):
    out = tmp_path / "both.parquet"
    assert main(["--data", str(dataset), "--split", "val,test", "--out", str(out)]) == 0
    found = pq.read_table(out)["split"].to_pylist()
    rows = [r["split"] for r in read_manifest(dataset).to_pylist() if r["split"] in ("val", "test")]
    assert sorted(found) == sorted(rows) and {"val", "test"} <= set(found)
    with pytest.raises(SystemExit) as stop:
        main(["--data", str(dataset), "--split", "val,tset", "--out", str(tmp_path / "x.parquet")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "'val,tset'" in err and "joined by commas" in err


def test_a_trust_bound_keeps_the_long_sigma_estimates_searched_and_is_checked(
    dataset, tmp_path, searches_asked, capsys
):
    """--trust-sigma-m: a vouched-for estimate is trusted (ICP only refines it) only where its
    σ is no longer than the bound; the bound must be positive and needs a learned file."""
    from stereo_lightning.classical.hybrid import LearnedStarts, trust_bound

    test_ids = [r["sample_id"] for r in read_manifest(dataset).to_pylist() if r["split"] == "test"]
    short = _learned_file(dataset, tmp_path / "short.parquet", sigma=0.1, flags=False)
    long = _learned_file(dataset, tmp_path / "long.parquet", sigma=0.5, flags=False)
    assert all(LearnedStarts(long).is_trusted(i) for i in test_ids)  # no bound: the flag alone
    assert not any(LearnedStarts(long, 0.3).is_trusted(i) for i in test_ids)  # ‖σ‖ 0.87 m
    assert all(LearnedStarts(short, 0.3).is_trusted(i) for i in test_ids)  # ‖σ‖ 0.17 m
    assert trust_bound(short, split="test") == pytest.approx(0.1 * np.sqrt(3))
    assert trust_bound(short, split="val") is None  # no validation rows in it

    asked = searches_asked
    out = tmp_path / "hybrid.parquet"
    command = ["--data", str(dataset), "--out", str(out), "--start-from", str(long)]
    assert main([*command, "--trust-sigma-m", "0.3"]) == 0
    assert asked and all(asked)  # every pair searched: none within the bound
    for bad, match in (("0", "must be positive"), ("-1", "must be positive")):
        assert main([*command, "--overwrite", "--trust-sigma-m", bad]) == 2
        assert match in capsys.readouterr().err
    alone = ["--data", str(dataset), "--out", str(tmp_path / "x.parquet"), "--trust-sigma-m", "1"]
    assert main(alone) == 2 and "needs --start-from" in capsys.readouterr().err


def test_a_window_margin_searches_the_trusted_pairs_windows_and_is_checked(
    dataset, tmp_path, monkeypatch, capsys
):
    """--window-margin-m: SGBM matches the learned start's window, every row of a wider one
    where the start is flagged; the margin needs a learned file and must not be negative."""
    import stereo_lightning.classical.pipeline as pipeline

    windows = []
    real = pipeline.disparity_map
    monkeypatch.setattr(pipeline, "disparity_map",
                        lambda *a, **k: windows.append(a[3] if len(a) > 3 else None)
                        or real(*a, **k))  # fmt: skip
    test_ids = [r["sample_id"] for r in read_manifest(dataset).to_pylist() if r["split"] == "test"]
    flags = np.arange(len(test_ids)) % 2 == 1
    learned = _learned_file(dataset, tmp_path / "flagged.parquet", flags=flags)
    out = tmp_path / "hybrid.parquet"
    command = ["--data", str(dataset), "--out", str(out), "--start-from", str(learned)]
    assert main([*command, "--window-margin-m", "1.0"]) == 0
    order = [r["sample_id"] for r in read_manifest(dataset).to_pylist() if r["split"] == "test"]
    assert all(w is not None for w in windows)
    flagged = [bool(flags[test_ids.index(i)]) for i in order]
    sizes = [(w.rows[1] - w.rows[0]) * (w.cols[1] - w.cols[0]) for w in windows]
    trusted = [s for s, f in zip(sizes, flagged, strict=True) if not f]
    wide = [s for s, f in zip(sizes, flagged, strict=True) if f]
    assert min(wide) > max(trusted)
    assert main([*command, "--overwrite", "--window-margin-m", "-1"]) == 2
    assert "window margin must be at least 0" in capsys.readouterr().err
    alone = ["--data", str(dataset), "--out", str(tmp_path / "x.parquet"), "--window-margin-m", "1"]
    assert main(alone) == 2 and "needs --start-from" in capsys.readouterr().err


def test_a_start_file_of_values_no_model_gives_is_refused_before_any_pair(
    dataset, tmp_path, capsys
):
    learned = _learned_file(dataset, tmp_path / "learned.parquet", offset=(1e300, 0.0, 0.0))
    out = tmp_path / "hybrid.parquet"
    capsys.readouterr()
    assert main(["--data", str(dataset), "--out", str(out), "--start-from", str(learned)]) == 2
    err = capsys.readouterr().err
    assert "beyond ±1e+06" in err and err.count("\n") == 1
    assert not out.exists()


def test_the_sparse_rule_keeps_a_thin_clouds_refinement_and_is_checked(
    dataset, tmp_path, monkeypatch, capsys
):
    """--sparse-within-sigmas: a fit flagged for its thin cloud alone that refined the learned
    start answers (path ``sparse-from-learned``) where the learned answer would otherwise;
    the bound must be positive and needs a learned file."""
    from dataclasses import replace

    from stereo_lightning.classical.pipeline import ClassicalEstimator

    real = ClassicalEstimator.fit
    monkeypatch.setattr(
        ClassicalEstimator,
        "fit",  # every cloud read as too thin to vouch
        lambda self, *a, **k: replace(real(self, *a, **k), low_confidence=True),
    )
    learned = _learned_file(dataset, tmp_path / "learned.parquet", offset=(0.3, 0, 0), flags=False)
    out = tmp_path / "hybrid.parquet"
    command = ["--data", str(dataset), "--out", str(out), "--start-from", str(learned)]
    assert main(command) == 0
    assert set(pq.read_table(out)["path"].to_pylist()) <= {"learned"}
    assert main([*command, "--overwrite", "--sparse-within-sigmas", "3"]) == 0
    table = pq.read_table(out)
    assert "sparse-from-learned" in table["path"].to_pylist()
    assert table.schema.metadata[b"stereo_lightning.sparse_within_sigmas"] == b"3.0"
    assert main([*command, "--overwrite", "--sparse-within-sigmas", "0"]) == 2
    assert "must be positive" in capsys.readouterr().err
    alone = ["--data", str(dataset), "--out", str(tmp_path / "x.parquet"),
             "--sparse-within-sigmas", "3"]  # fmt: skip
    assert main(alone) == 2 and "needs --start-from" in capsys.readouterr().err

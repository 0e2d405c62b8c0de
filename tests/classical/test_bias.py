"""classical.bias: ICP's systematic error fitted on validation rows and taken off the rest."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.classical.bias import (
    METADATA_KEY,
    AxisBias,
    biases_from_json,
    debiased_by_group,
    debiased_table,
    family_of_rows,
    fit_bias,
    main,
)
from stereo_lightning.dataset import DatasetError
from stereo_lightning.errors import InputError
from stereo_lightning.evaluation.predictions import predictions_table

SLOPE = (0.002, 0.008, 0.006)
OFFSET = (0.015, -0.004, -0.02)


def biased(count: int, seed: int, gross: int = 0):
    """Truths in the reproduction's box, estimates with SLOPE/OFFSET's bias, 1 cm of noise and
    ``gross`` misses of metres."""
    rng = np.random.default_rng(seed)
    true = np.c_[rng.uniform(12, 20, count), rng.uniform(-7, 7, count), rng.uniform(-5, 7, count)]
    predicted = (true * (1 + np.asarray(SLOPE)) + OFFSET) + rng.normal(0, 0.01, true.shape)
    predicted[:gross] += rng.choice([-1, 1], (gross, 3)) * rng.uniform(1, 4, (gross, 3))
    return predicted, true


def hybrid_file(path, count=200, paths=None, splits=None):
    predicted, true = biased(count, seed=1, gross=6)
    splits = splits if splits is not None else np.where(np.arange(count) % 2, "val", "test")
    paths = paths if paths is not None else np.array(["classical-from-learned"] * count)
    table = predictions_table(np.arange(count), predicted, true, splits,
                              metadata={"stereo_lightning.model": "hybrid"},
                              extra={"path": paths})  # fmt: skip
    pq.write_table(table, path)
    return path, predicted, true


def test_the_fit_finds_the_bias_through_gross_misses_and_takes_it_off():
    predicted, true = biased(300, seed=0, gross=15)  # 5 % of misses by metres
    bias = fit_bias(predicted, true, "affine")
    np.testing.assert_allclose(bias.slope, SLOPE, atol=7e-4)
    np.testing.assert_allclose(bias.offset_m, OFFSET, atol=0.01)
    clean, truth = biased(300, seed=2)
    before = np.linalg.norm(clean - truth, axis=1)
    for fitted in (bias, fit_bias(predicted, true)):  # the quadratic model holds the affine one
        after = np.linalg.norm(fitted.correct(clean) - truth, axis=1)
        assert np.median(after) < 0.35 * np.median(before)
        assert AxisBias.from_json(fitted.to_json()) == fitted


def test_the_quadratic_model_follows_a_depth_error_that_grows_off_the_axis():
    """A depth error of 0.1 % of the offset from the optical axis squared (y² + z², m²),
    which no affine function of the depth alone can follow."""
    rng = np.random.default_rng(4)

    def draw(count):
        true = np.c_[rng.uniform(12, 20, count), rng.uniform(-7, 7, count),
                     rng.uniform(-5, 7, count)]  # fmt: skip
        predicted = true + rng.normal(0, 0.005, true.shape)
        predicted[:, 0] += 0.001 * (true[:, 1] ** 2 + true[:, 2] ** 2)
        return predicted, true

    predicted, true = draw(400)
    quadratic, affine = fit_bias(predicted, true), fit_bias(predicted, true, "affine")
    assert quadratic.quadratic is not None and affine.quadratic is None
    np.testing.assert_allclose(quadratic.quadratic[0][4:], [0.001, 0.001], atol=1e-4)
    clean, truth = draw(400)

    def depth_rmse(bias):
        return float(np.sqrt(np.mean((bias.correct(clean)[:, 0] - truth[:, 0]) ** 2)))

    assert depth_rmse(quadratic) < 1.2 * 0.005 < 3 * 0.005 < depth_rmse(affine)  # 5 mm: noise
    with pytest.raises(InputError, match="--model 'cubic'"):
        fit_bias(predicted, true, "cubic")
    with pytest.raises(DatasetError, match="six coefficients"):
        AxisBias.from_dict({**json.loads(quadratic.to_json()), "quadratic": [[0.0] * 5] * 3})


def test_icp_rows_are_corrected_out_of_sample_and_the_learned_ones_are_kept(tmp_path):
    count = 200
    paths = np.array(["classical-from-learned"] * count, dtype=object)
    paths[::10] = "learned"  # the learned answer: not ICP's, nothing to correct
    source, predicted, true = hybrid_file(tmp_path / "hybrid.parquet", count, paths=paths)
    table, bias = debiased_table(pq.read_table(source), "affine")  # 3 terms: 45-row folds hold
    corrected = np.stack([table.column(c).to_numpy() for c in ("x_pred", "y_pred", "z_pred")], 1)
    learned = paths == "learned"
    np.testing.assert_array_equal(corrected[learned], predicted[learned])
    split = np.asarray(table.column("split").to_pylist())
    tested = ~learned & (split == "test")
    np.testing.assert_allclose(corrected[tested], bias.correct(predicted[tested]))
    # Each validation row by the other fold's fit: close to, but not, the whole split's.
    validated = ~learned & (split == "val")
    whole = bias.correct(predicted[validated])
    assert not np.allclose(corrected[validated], whole, atol=1e-9, rtol=0)
    np.testing.assert_allclose(corrected[validated], whole, atol=6e-3)  # 45-row folds
    error = lambda p: np.median(np.linalg.norm(p - true[tested], axis=1))  # noqa: E731
    assert error(corrected[tested]) < 0.5 * error(predicted[tested])
    saved = json.loads(table.schema.metadata[METADATA_KEY])
    assert saved["pairs"] == validated.sum() and len(saved["slope"]) == 3
    assert table.schema.metadata[b"stereo_lightning.model"] == b"hybrid"
    assert table.column_names == pq.read_table(source).column_names


def test_a_file_without_enough_validation_rows_is_refused(tmp_path):
    none, *_ = hybrid_file(tmp_path / "test-only.parquet", 100, splits=np.array(["test"] * 100))
    with pytest.raises(InputError, match="no validation rows"):
        debiased_table(pq.read_table(none))
    splits = np.array(["test"] * 100, dtype=object)
    splits[:20] = "val"
    few, *_ = hybrid_file(tmp_path / "few.parquet", 100, splits=splits)
    with pytest.raises(InputError, match="at least 60"):
        debiased_table(pq.read_table(few))


def test_the_command_writes_the_corrected_file_and_its_fit_and_refuses_bad_input(tmp_path, capsys):
    source, *_ = hybrid_file(tmp_path / "hybrid.parquet")
    out, fit = tmp_path / "debiased.parquet", tmp_path / "bias.json"
    command = ["--predictions", str(source), "--out", str(out), "--bias-out", str(fit)]
    assert main(command) == 0
    assert "fitted on" in capsys.readouterr().out
    bias = AxisBias.from_json(fit.read_text())
    assert bias.quadratic is not None  # the default model
    affine_fit = tmp_path / "affine.json"
    assert main([*command[:2], "--out", str(tmp_path / "affine.parquet"), "--bias-out",
                 str(affine_fit), "--model", "affine"]) == 0  # fmt: skip
    np.testing.assert_allclose(AxisBias.from_json(affine_fit.read_text()).slope, SLOPE, atol=2e-3)
    written = out.read_bytes()
    assert main(command) == 2 and "exists" in capsys.readouterr().err
    assert out.read_bytes() == written  # nothing already written is lost
    # A clean run's fit on another run's rows: every ICP row corrected by that one fit.
    other, predicted, _ = hybrid_file(tmp_path / "other.parquet", count=60)
    applied = tmp_path / "applied.parquet"
    assert main(["--predictions", str(other), "--fit-on", str(source), "--out", str(applied)]) == 0
    found = pq.read_table(applied)
    corrected = np.stack([found.column(c).to_numpy() for c in ("x_pred", "y_pred", "z_pred")], 1)
    np.testing.assert_allclose(corrected, bias.correct(predicted))
    garbage = tmp_path / "garbage.parquet"
    garbage.write_text("not parquet")
    for argv, message in (
        (
            ["--predictions", str(tmp_path / "missing.parquet"), "--out", str(out)],
            "no such predictions file",
        ),
        (
            ["--predictions", str(garbage), "--out", str(tmp_path / "x.parquet")],
            "not a readable Parquet",
        ),
        (["--predictions", str(source), "--out", str(source), "--overwrite"], "is the input"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0]


def test_each_family_gets_its_own_fit_and_a_family_with_too_few_rows_is_named():
    """Two receivers biased oppositely in depth: one pooled fit would help neither."""
    rng = np.random.default_rng(3)
    count = 400
    true = np.c_[rng.uniform(12, 20, count), rng.uniform(-6, 6, count), rng.uniform(-4, 6, count)]
    family = np.where(np.arange(count) % 2, "fighter", "a10").astype(object)
    offset = np.where(family == "a10", 0.06, -0.05)[:, None] * [1, 0, 0]
    predicted = true * 1.006 + offset + rng.normal(0, 0.005, true.shape)
    split = np.where(np.arange(count) % 4 < 2, "val", "test")
    table = predictions_table(np.arange(count), predicted, true, split,
                              extra={"path": np.array(["classical"] * count)})  # fmt: skip
    corrected, biases = debiased_by_group(table, family, "affine")  # its offsets, read below
    assert set(biases) == {"a10", "fighter"}
    assert biases["a10"].offset_m[0] == pytest.approx(0.06, abs=0.01)
    assert biases["fighter"].offset_m[0] == pytest.approx(-0.05, abs=0.01)
    x = corrected.column("x_pred").to_numpy()
    test = split == "test"
    assert np.abs(x - true[:, 0])[test].mean() < 0.01  # pooled, each would keep ~5 cm
    assert biases_from_json(corrected.schema.metadata[METADATA_KEY].decode()) == biases
    by_default, _ = debiased_by_group(table, family)  # the quadratic model: as well
    assert np.abs(by_default.column("x_pred").to_numpy() - true[:, 0])[test].mean() < 0.01
    few = family.copy()
    few[:8] = "transport"  # 4 validation rows
    with pytest.raises(InputError, match=r"transport: 4 validation pairs.*at least 60"):
        debiased_by_group(table, few)


def test_the_family_of_each_row_comes_from_the_datasets_manifest(tmp_path):
    from stereo_lightning.dataset.manifest import read_manifest
    from stereo_lightning.testing import write_fake_dataset

    data = write_fake_dataset(tmp_path / "data", name="fake-bias", size=(64, 36))
    rows = read_manifest(data).to_pylist()[:5]
    ids = [r["sample_id"] for r in rows]
    true = np.array([[r["x"], r["y"], r["z"]] for r in rows])
    table = predictions_table(ids, true, true, "test")
    found = family_of_rows(table, data)
    assert list(found) == [r.get("receiver_family") or "" for r in rows]
    stranger = predictions_table([10**9], true[:1], true[:1], "test")
    with pytest.raises(InputError, match="no sample 1000000000"):
        family_of_rows(stranger, data)

"""The streaming predictor over a dataset's sequences gives the batch model's predictions."""

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from stereo_lightning.data.cache import load_split_arrays
from stereo_lightning.data.datamodules import images_to_float
from stereo_lightning.inference import stream_predict
from stereo_lightning.models import build_cnn, build_cnn_lstm
from stereo_lightning.testing import write_fake_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("streamed") / "rnn-fake"
    return write_fake_dataset(root, name="rnn-fake", kind="sequence", splits={"test": 3})


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = build_cnn_lstm("tiny", "full_train", hidden=32).eval()
    with torch.no_grad():
        model.cnn.regressor[-1].bias.copy_(torch.tensor([15.0, 2.0, -1.0]))
    model.head.output_scaling.set_statistics([16.0, 0.5, -1.0], [2.5, 5.0, 3.5])
    path = tmp_path_factory.mktemp("ckpt") / "cnn_lstm.ckpt"
    state = {f"model.{k}": v for k, v in model.state_dict().items()}
    torch.save({"state_dict": state}, path)
    return path, model


def test_streamed_predictions_equal_the_batch_models(dataset, checkpoint, tmp_path):
    path, model = checkpoint
    out = tmp_path / "stream.parquet"
    assert stream_predict.main([str(path), "--data", str(dataset), "--out", str(out)]) == 0
    table = pq.read_table(out).to_pydict()
    arrays = load_split_arrays(dataset, "test", size=(64, 36), frames=4)
    with torch.no_grad():
        expected = model(images_to_float(torch.from_numpy(np.asarray(arrays.images)))).numpy()
    predicted = np.stack([table[f"{a}_pred"] for a in "xyz"], axis=1)
    np.testing.assert_allclose(predicted, expected, rtol=2e-6, atol=1e-5)
    np.testing.assert_array_equal(table["sample_id"], arrays.sample_ids)
    np.testing.assert_allclose(table["x_true"], arrays.labels[:, 0])
    assert all(ms > 0 for ms in table["latency_ms"])


def test_int8_predictions_differ_but_stay_close(dataset, checkpoint, tmp_path):
    path, _ = checkpoint
    paths = {p: tmp_path / f"{p}.parquet" for p in ("fp32", "int8")}
    for precision, out in paths.items():
        args = [str(path), "--data", str(dataset), "--out", str(out), "--precision", precision]
        assert stream_predict.main(args) == 0
    exact, reduced = (
        np.stack([pq.read_table(p).column(f"{a}_pred").to_numpy() for a in "xyz"], axis=1)
        for p in paths.values()
    )
    difference = np.abs(exact - reduced).max()
    assert 0 < difference < 0.05 * np.abs(exact).max()


def test_a_cnn_checkpoint_or_an_existing_output_fails_in_one_line(
    dataset, checkpoint, tmp_path, capsys
):
    cnn = tmp_path / "cnn.ckpt"
    torch.save(
        {"state_dict": {f"model.{k}": v for k, v in build_cnn("tiny").state_dict().items()}}, cnn
    )
    out = tmp_path / "p.parquet"
    assert stream_predict.main([str(cnn), "--data", str(dataset), "--out", str(out)]) == 2
    assert "not a CNN-LSTM" in capsys.readouterr().err
    out.write_text("keep me")
    path, _ = checkpoint
    assert stream_predict.main([str(path), "--data", str(dataset), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_text() == "keep me"

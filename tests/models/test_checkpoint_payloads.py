"""A checkpoint is data: a file whose pickle would run a command is refused by every entry
point that loads one, in one line with exit status 2, and the command never runs."""

import pytest

from stereo_lightning.models.errors import UnsafeCheckpoint
from stereo_lightning.models.registry import build_cnn, load_model, read_state_dict

# Imported here, not in a test: Lightning's log handler binds the stderr of its first import.
from stereo_lightning.tasks.cli import main as training_cli
from stereo_lightning.testing import write_fake_dataset
from tests.helpers import payload_checkpoint, tiny_fit_args
from tests.tiny_fit import fit_config

SMALL = (64, 36)


@pytest.fixture
def evil(tmp_path):
    """A checkpoint with a real tiny CNN's weights and a payload beside them."""
    marker = tmp_path / "payload-ran"
    weights = build_cnn("tiny", input_size=(3, SMALL[1], SMALL[0])).state_dict()
    path = payload_checkpoint(
        tmp_path / "evil.ckpt", marker, {f"model.{k}": v for k, v in weights.items()}
    )
    return {"path": path, "marker": marker}


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    base = tmp_path_factory.mktemp("payload-pairs")
    return write_fake_dataset(base / "pairs", name="pairs", size=SMALL)


def _one_line_refusal(capsys, code) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    said = [line for line in err.splitlines() if not line.startswith("INFO: ")]  # Lightning's
    assert len(said) == 1 and said[0].startswith("error: "), err
    return said[0]


def test_the_loaders_refuse_it(evil):
    for load in (read_state_dict, load_model):  # load_model is the pair predictor's loader
        with pytest.raises(UnsafeCheckpoint, match="loaded as data, never as code"):
            load(evil["path"])
    assert not evil["marker"].exists()


def test_export_and_stream_refuse_it(evil, tmp_path, capsys):
    from stereo_lightning.inference.export import main as export
    from stereo_lightning.inference.stream_predict import main as stream

    err = _one_line_refusal(capsys, export([str(evil["path"]), str(tmp_path / "m.onnx")]))
    assert "never as code" in err and not (tmp_path / "m.onnx").exists()
    seqs = tmp_path / "no-data-needed"
    code = stream([str(evil["path"]), "--data", str(seqs), "--out", str(tmp_path / "s.parquet")])
    assert "never as code" in _one_line_refusal(capsys, code)
    assert not evil["marker"].exists()


def _cli(args) -> int:
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("sys.argv", ["stereo_lightning"])
        try:
            training_cli(args)
        except SystemExit as stop:
            return stop.code
    return 0


@pytest.mark.parametrize("subcommand", ["fit", "validate", "test", "predict"])
def test_the_training_cli_refuses_it_as_ckpt_path(subcommand, evil, pairs, tmp_path, capsys):
    args = [
        *tiny_fit_args(pairs, tmp_path / "runs", epochs=None, subcommand=subcommand),
        "--ckpt_path", str(evil["path"]),
    ]  # fmt: skip
    err = _one_line_refusal(capsys, _cli(args))
    assert "never as code" in err and not evil["marker"].exists()


def test_weights_only_false_is_refused(pairs, tmp_path, capsys):
    args = [*tiny_fit_args(pairs, tmp_path / "runs", epochs=0), "--weights_only", "false"]
    assert "--weights_only false is refused" in _one_line_refusal(capsys, _cli(args))


def test_a_cnn_lstm_fit_refuses_it_as_its_cnn_checkpoint(evil, tmp_path):
    seqs = write_fake_dataset(
        tmp_path / "seqs", name="seqs", kind="sequence", size=SMALL,
        splits={"train": 4, "val": 2, "test": 2},
    )  # fmt: skip
    with pytest.raises(SystemExit) as stop:
        fit_config(tmp_path, {
            "model": {"class_path": "stereo_lightning.tasks.SequenceRegressionTask",
                      "init_args": {"cnn_arch": "tiny", "variant": "transfer-train",
                                    "cnn_checkpoint": str(evil["path"]), "hidden": 8,
                                    "input_size": list(SMALL)}},
            "data": {"class_path": "stereo_lightning.data.datamodules.StereoSequenceDataModule",
                     "init_args": {"root": str(seqs), "batch_size": 2}},
            "trainer": {"max_epochs": 1, "enable_progress_bar": False},
        })  # fmt: skip
    assert stop.value.code == 2 and not evil["marker"].exists()


def test_a_raw_pickle_is_refused_without_torchs_warning(tmp_path, capsys):
    import warnings

    from stereo_lightning.inference.export import main as export
    from tests.helpers import pickle_payload

    marker = tmp_path / "payload-ran"
    raw = tmp_path / "raw.ckpt"
    raw.write_bytes(pickle_payload(marker))
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        err = _one_line_refusal(capsys, export([str(raw), str(tmp_path / "m.onnx")]))
    assert "never as code" in err and not marker.exists()
    assert not [w for w in said if "pickle protocol" in str(w.message)]


def test_a_payload_resumed_as_last_is_refused_in_one_line(evil, pairs, tmp_path, capsys):
    import shutil

    checkpoints = tmp_path / "runs" / "evil" / "v0" / "checkpoints"
    checkpoints.mkdir(parents=True)
    shutil.copy(evil["path"], checkpoints / "last.ckpt")
    args = [
        *tiny_fit_args(pairs, tmp_path / "runs"),
        "--trainer.logger.init_args.name", "evil", "--trainer.logger.init_args.version", "v0",
        "--ckpt_path", "last",
    ]  # fmt: skip
    assert "never as code" in _one_line_refusal(capsys, _cli(args))
    assert not evil["marker"].exists()

"""No command destroys its own input: every writer with ``--out`` (or ``--overwrite``) refuses
an output that is an input, a file of a dataset or a run's checkpoints, or a tracked file, in
one line, before it reads or writes anything. Each command here fails at the guard, so the
files need only exist (none is a real checkpoint or dataset)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from stereo_lightning.errors import InputError
from stereo_lightning.output_guard import refuse_destructive_output
from tests.helpers import REPO


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def files(tmp_path):
    """A checkpoint, a predictions file, and a dataset folder with its manifest."""
    checkpoint = tmp_path / "C.ckpt"
    checkpoint.write_bytes(b"a checkpoint")
    predictions = tmp_path / "S.parquet"
    predictions.write_bytes(b"predictions")
    dataset = tmp_path / "D"
    (dataset / "manifest").mkdir(parents=True)
    (dataset / "dataset.json").write_text("{}")
    shard = dataset / "manifest" / "shard-00000-of-00001.parquet"
    shard.write_bytes(b"a manifest")
    return {"ckpt": checkpoint, "predictions": predictions, "dataset": dataset, "shard": shard}


def test_an_input_is_refused_however_it_is_spelled(tmp_path, files):
    source = files["predictions"]
    (tmp_path / "sub").mkdir()
    (tmp_path / "link.parquet").symlink_to(source)
    os.link(source, tmp_path / "hard.parquet")
    for out in (source, tmp_path / "sub" / ".." / "S.parquet", tmp_path / "link.parquet",
                tmp_path / "hard.parquet"):  # fmt: skip
        with pytest.raises(InputError, match="is the input"):
            refuse_destructive_output(out, [source])
    with pytest.raises(InputError, match="inside the input"):
        refuse_destructive_output(tmp_path / "sub" / "x.parquet", [tmp_path / "sub"])
    refuse_destructive_output(tmp_path / "other.parquet", [source, None])  # a new file: fine


def test_datasets_checkpoints_and_tracked_files_are_refused(tmp_path, files):
    with pytest.raises(InputError, match="inside the dataset"):
        refuse_destructive_output(files["shard"])
    with pytest.raises(InputError, match="inside the dataset"):
        refuse_destructive_output(files["dataset"], folder=True)
    with pytest.raises(InputError, match="checkpoint"):
        refuse_destructive_output(tmp_path / "new.ckpt")
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    with pytest.raises(InputError, match="checkpoints"):
        refuse_destructive_output(tmp_path / "run" / "checkpoints" / "m.onnx")
    with pytest.raises(InputError, match="tracked by git"):
        refuse_destructive_output(REPO / "README.md")
    with pytest.raises(InputError, match="tracked by git"):
        refuse_destructive_output(REPO / "docs", folder=True)
    refuse_destructive_output(tmp_path / "run" / "report", folder=True)  # a new folder: fine


def test_without_git_the_other_rules_still_hold(tmp_path, files, monkeypatch):
    from stereo_lightning import output_guard

    output_guard._tracked_files.cache_clear()
    monkeypatch.setenv("PATH", str(tmp_path))  # no git to be found
    try:
        refuse_destructive_output(REPO / "README.md")  # no list of tracked files: not refused
        with pytest.raises(InputError, match="inside the dataset"):
            refuse_destructive_output(files["shard"])
    finally:
        output_guard._tracked_files.cache_clear()


def _commands(files, tmp_path):
    """Each writer, told to write over something it must not destroy."""
    ckpt, predictions = str(files["ckpt"]), str(files["predictions"])
    dataset, shard = str(files["dataset"]), str(files["shard"])
    return {
        "export": ("stereo_lightning.inference.export", [ckpt, ckpt, "--overwrite"]),
        "stream": ("stereo_lightning.inference.stream_predict",
                   [ckpt, "--data", dataset, "--out", ckpt, "--overwrite"]),
        "classical-manifest": ("stereo_lightning.classical.cli",
                               ["--data", dataset, "--out", shard, "--overwrite"]),
        "classical-start": ("stereo_lightning.classical.cli",
                            ["--data", dataset, "--start-from", predictions,
                             "--out", predictions, "--overwrite"]),
        "evaluate": ("stereo_lightning.evaluation.cli",
                     ["--data", dataset, "--predictions", predictions, "--out", dataset,
                      "--overwrite"]),
        "ensemble": ("stereo_lightning.evaluation.ensemble",
                     ["--predictions", predictions, predictions, "--out", predictions,
                      "--overwrite"]),
        "bias": ("stereo_lightning.classical.bias",
                 ["--predictions", predictions, "--out", predictions, "--overwrite"]),
        "bias-out": ("stereo_lightning.classical.bias",
                     ["--predictions", predictions, "--out", str(tmp_path / "new.parquet"),
                      "--bias-out", ckpt]),
        "svr-predict": ("stereo_lightning.svr.cli",
                        ["predict", "--model", ckpt, "--data", dataset, "--out", shard]),
        "svr-fit": ("stereo_lightning.svr.cli",
                    ["fit", "--data", dataset, "--out", str(files["dataset"] / "svr")]),
    }  # fmt: skip


@pytest.mark.parametrize(
    "name",
    ["export", "stream", "classical-manifest", "classical-start", "evaluate", "ensemble", "bias",
     "bias-out", "svr-predict", "svr-fit"],
)  # fmt: skip
def test_every_writer_refuses_to_destroy_what_it_was_given(name, files, tmp_path, capsys):
    import importlib

    before = {path: digest(path) for path in tmp_path.rglob("*") if path.is_file()}
    module, args = _commands(files, tmp_path)[name]
    assert importlib.import_module(module).main(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert {path: digest(path) for path in tmp_path.rglob("*") if path.is_file()} == before


def test_preview_and_degrade_refuse_an_output_inside_their_dataset(tmp_path, capsys):
    from stereo_lightning.studio import degrade, preview
    from stereo_lightning.testing import write_fake_dataset

    data = write_fake_dataset(tmp_path / "clean", name="clean", size=(32, 18))
    before = {path: digest(path) for path in data.rglob("*") if path.is_file()}
    assert preview.main(["--data", str(data), "--out", str(data / "preview")]) == 2
    config = sorted((REPO / "configs" / "degrade").glob("*.yaml"))[0]
    assert degrade.main(["--data", str(data), "--config", str(config), "--out",
                         str(data / "degraded")]) == 2  # fmt: skip
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all("inside the dataset" in line for line in lines), lines
    assert {path: digest(path) for path in data.rglob("*") if path.is_file()} == before


@pytest.mark.parametrize(
    "module, args",
    [
        ("stereo_lightning.pipelines.demo", ["--out"]),
        ("stereo_lightning.pipelines.demo_seeds", ["--out"]),
        ("stereo_lightning.pipelines.reproduce", ["--out"]),
        ("stereo_lightning.pipelines.gap", ["--out"]),
        ("stereo_lightning.pipelines.curve", ["--out"]),
        ("stereo_lightning.pipelines.keypoints", ["--out"]),
        ("stereo_lightning.pipelines.keypoint_curve", ["--reports"]),
        ("stereo_lightning.classical.rectification_cost",
         ["--data", "D", "--drifted", "D", "--out"]),
    ],
)  # fmt: skip
def test_every_pipeline_refuses_a_report_folder_inside_a_dataset(module, args, files, capsys):
    import importlib

    dataset = str(files["dataset"])
    args = [dataset if arg == "D" else arg for arg in args] + [dataset]
    before = {path: digest(path) for path in files["dataset"].rglob("*") if path.is_file()}
    assert importlib.import_module(module).main(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "inside the dataset" in lines[0], lines
    assert {path: digest(path) for path in files["dataset"].rglob("*") if path.is_file()} == before

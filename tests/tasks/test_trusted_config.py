"""A training config is data: it names only the project's, Lightning's and torch's classes,
never a callable (``LambdaCallback``'s hooks, ``os.system``), and its files pass the bounded
reader (size, UTF-8, no duplicate key). Each is refused in one line before jsonargparse
imports or reads anything; nothing here trains."""

from __future__ import annotations

import pytest
import yaml

from stereo_lightning.studio.plain_yaml import ConfigRefused
from stereo_lightning.tasks.cli import main
from stereo_lightning.tasks.trusted_config import check_names

TASK = "stereo_lightning.tasks.PositionRegressionTask"
CONFIG = {
    "model": {"class_path": TASK, "init_args": {"arch": "tiny", "input_size": [64, 36]}},
    "data": {"class_path": "stereo_lightning.data.datamodules.StereoPairDataModule",
             "init_args": {"root": "datasets/none", "batch_size": 4}},
    "trainer": {"max_epochs": 1, "logger": {
        "class_path": "lightning.pytorch.loggers.TensorBoardLogger",
        "init_args": {"save_dir": "runs"}}},
}  # fmt: skip
LAMBDA = {"class_path": "lightning.pytorch.callbacks.LambdaCallback",
          "init_args": {"on_fit_start": "os.system"}}  # fmt: skip


def test_names_outside_the_allowed_namespaces_are_refused():
    check_names(CONFIG)  # the project's configs: fine
    check_names({"root": "datasets/cnn-12-20.v2", "config": "model.yaml", "lr": "1e-3"})
    for value, match in [
        ({"trainer": {"callbacks": [LAMBDA]}}, "LambdaCallback"),
        ({"trainer": {"callbacks": ["LambdaCallback"]}}, "LambdaCallback"),
        ({"trainer": {"callbacks": [{"class_path": "os.system"}]}}, "os.system"),
        ({"model": {"init_args": {"loss": "subprocess.run"}}}, "subprocess.run"),
    ]:
        with pytest.raises(ConfigRefused, match=match):
            check_names(value)


def refused(capsys, args: list[str], match: str) -> None:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", *args])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], lines


def _config(tmp_path, name: str, content) -> str:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    return str(path)


@pytest.fixture(autouse=True)
def no_argv(monkeypatch, tmp_path):
    monkeypatch.setattr("sys.argv", ["stereo_lightning"])
    monkeypatch.chdir(tmp_path)


def test_bad_config_files_are_one_line(tmp_path, capsys):
    text = yaml.safe_dump(CONFIG)
    with_lambda = {**CONFIG, "trainer": {**CONFIG["trainer"], "callbacks": [LAMBDA]}}
    for content, match in [
        (with_lambda, "LambdaCallback is refused"),
        (text + "trainer:\n  max_epochs: 2\n", "duplicate key 'trainer'"),
        (text.encode("utf-16"), "not UTF-8"),
        ("a: " + "x" * (2 << 20) + "\n", "1 MiB"),
    ]:
        refused(capsys, ["--config", _config(tmp_path, "c.yaml", content)], match)
    refused(capsys, ["--config", "/dev/zero"], "not a regular file")
    refused(capsys, ["--config=/dev/zero"], "not a regular file")


def test_callables_on_the_command_line_are_one_line(tmp_path, capsys):
    config = _config(tmp_path, "ok.yaml", CONFIG)
    for extra, match in [
        (["--trainer.callbacks+=LambdaCallback", "--trainer.callbacks.on_fit_start=os.system"],
         "LambdaCallback"),
        (["--trainer.callbacks", "[{class_path: os.system}]"], "os.system"),
        (["--trainer.logger", "{class_path: subprocess.Popen}"], "subprocess.Popen"),
        (["--model", "subprocess.Popen"], "subprocess.Popen"),
        (["--model.init_args.arch", "os.system"], "os.system"),
    ]:  # fmt: skip
        refused(capsys, ["--config", config, *extra], match)

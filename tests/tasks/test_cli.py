"""The training CLI in-process, with the repository's own configs: fit/test/predict, logs,
checkpoints, predictions, and one-line refusals of bad input."""

import itertools
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from stereo_lightning.data.datamodules import MemmapSplit
from stereo_lightning.dataset.manifest import read_manifest
from stereo_lightning.tasks import PositionRegressionTask
from stereo_lightning.tasks.cli import StereoCLI, build_cli, main
from stereo_lightning.tasks.tag_units import unit_of
from stereo_lightning.testing import write_fake_dataset

REPO = Path(__file__).resolve().parents[2]
RECIPES = REPO / "configs" / "train" / "model"
SMALL = (64, 36)


@pytest.fixture(autouse=True)
def one_thread(monkeypatch):
    monkeypatch.setattr("sys.argv", ["stereo_lightning"])  # pytest's own flags are not ours
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # two OpenMP threads on a shared 2-core machine crawl
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    base = tmp_path_factory.mktemp("datasets")
    return {
        "tiny": write_fake_dataset(base / "tiny", name="tiny", size=SMALL),
        "pairs": write_fake_dataset(base / "pairs", name="pairs", size=(320, 180)),
        "seqs": write_fake_dataset(
            base / "seqs",
            name="seqs",
            kind="sequence",
            size=(320, 180),
            splits={"train": 2, "val": 2, "test": 2},
        ),
    }


def tiny_config(tmp_path: Path, root: Path, **model) -> Path:
    config = {
        "model": {
            "class_path": "stereo_lightning.tasks.PositionRegressionTask",
            "init_args": {"arch": "tiny", "input_size": list(SMALL), "lr": 0.01, **model},
        },
        "data": {
            "class_path": "stereo_lightning.data.datamodules.StereoPairDataModule",
            "init_args": {"root": str(root), "batch_size": 4},
        },
        "trainer": {"max_epochs": 3, "enable_progress_bar": False, "log_every_n_steps": 1},
    }
    path = tmp_path / f"tiny-{len(list(tmp_path.glob('tiny-*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def data_args(root: Path, batch_size: int = 2) -> list[str]:
    return [
        "--data.init_args.root", str(root),
        "--data.init_args.dataset_name", root.name,
        "--data.init_args.batch_size", str(batch_size),
    ]  # fmt: skip


def refused(capsys, args: list[str], match: str) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and match in err[-1], err[-1]
    assert not any("Traceback" in line for line in err)
    return err[-1]


class ParseOnlyCLI(StereoCLI):
    def instantiate_classes(self) -> None:  # check the config, build nothing
        pass


def composed(recipe: Path, root: str, *extra: str):
    args = ["--config", str(recipe), "--data.init_args.root", root, *extra]
    return build_cli(args, run=False, cli_class=ParseOnlyCLI).config


def dataset_for(recipe: Path) -> str:
    sequences = "Sequence" in yaml.safe_load(recipe.read_text())["model"]["class_path"]
    return "datasets/rnn-12-20" if sequences else "datasets/cnn-12-20-bg"


@pytest.mark.parametrize("recipe", sorted(RECIPES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_recipe_composes_with_a_dataset_into_a_run_named_after_both(recipe):
    root = dataset_for(recipe)
    config = composed(recipe, root)
    model, data = config["model"], config["data"]
    assert model["class_path"].startswith("stereo_lightning.tasks.")
    assert data["init_args"]["root"] == root
    assert data["init_args"]["dataset_name"] is None  # the DataModule reads it from the root
    assert list(model["init_args"]["input_size"]) == list(data["init_args"]["size"])  # linked
    assert "size:" not in recipe.read_text().replace("_size:", ""), "stated once: input_size"
    assert "root:" not in recipe.read_text(), "a recipe names no dataset"
    name = config["trainer"]["logger"]["init_args"]["name"]
    prefix = {"PoseRegressionTask": "pose-yolo", "KeypointTask": "keypoint"}.get(
        model["class_path"].rpartition(".")[2],
        model["init_args"].get("variant") or model["init_args"].get("arch"),
    )
    assert name == f"{prefix}-{Path(root).name}"


def test_a_run_named_on_the_command_line_keeps_its_name():
    config = composed(RECIPES / "yolo.yaml", "datasets/cnn-12-20-bg",
                      "--trainer.logger.init_args.name", "mine")  # fmt: skip
    assert config["trainer"]["logger"]["init_args"]["name"] == "mine"
    config = composed(RECIPES / "yolo.yaml", "/data/my-boom-pairs")
    assert config["trainer"]["logger"]["init_args"]["name"] == "yolo-my-boom-pairs"


def fast_dev_run(recipe: str, root: Path, *extra: str):
    cli = main(
        ["fit", "--config", str(RECIPES / recipe), *data_args(root), "--trainer.fast_dev_run", "1",
         "--trainer.enable_progress_bar", "false", *extra]
    )  # fmt: skip
    assert cli.trainer.state.finished and cli.trainer.global_step == 1
    return cli


@pytest.mark.parametrize("recipe", ["yolo.yaml", "yolo-quick.yaml"])
def test_fast_dev_run_of_the_cnn_recipes(recipe, datasets, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cli = fast_dev_run(recipe, datasets["pairs"])
    assert cli.model.model.architecture == "yolo@3x180x320"


def test_fast_dev_run_of_full_train_cnn_lstm(datasets, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cli = fast_dev_run("full-train.yaml", datasets["seqs"], "--model.init_args.hidden", "32")
    assert cli.model.model.architecture == "cnn_lstm[yolo_strided@3x180x320,h32,t4]"


def test_fast_dev_run_of_transfer_train_from_a_cnn_checkpoint(
    datasets, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    cnn = PositionRegressionTask(arch="yolo")
    checkpoint = {"state_dict": {f"model.{k}": v for k, v in cnn.model.state_dict().items()}}
    torch.save(checkpoint, tmp_path / "yolo.ckpt")
    cli = fast_dev_run(
        "transfer-train.yaml", datasets["seqs"], "--model.init_args.hidden", "32",
        "--model.init_args.cnn_checkpoint", str(tmp_path / "yolo.ckpt"),
    )  # fmt: skip
    assert cli.model.model.architecture == "cnn_lstm[yolo@3x180x320,h32,t4]"
    refused(  # no checkpoint: the transfer variants refuse to start from random weights
        capsys,
        ["fit", "--config", str(RECIPES / "transfer-train.yaml"),
         *data_args(datasets["seqs"]), "--trainer.fast_dev_run", "1"],
        "set model.init_args.cnn_checkpoint",
    )  # fmt: skip


@pytest.fixture(scope="module")
def trained_run(datasets, tmp_path_factory):
    """One tiny run of 3 epochs through `fit`, shared by the tests that read its outputs."""
    work = tmp_path_factory.mktemp("run")
    config = tiny_config(work, datasets["tiny"])
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(work)
        patch.setattr("sys.argv", ["stereo_lightning"])
        torch.set_num_threads(1)
        cli = main(["fit", "--config", str(config)])
    run_dir = work / cli.trainer.log_dir  # relative to the working folder, as runs/ is
    return {"work": work, "config": config, "run_dir": run_dir, "cli": cli}


def test_a_runs_own_config_tests_and_predicts_in_its_folder_without_rewriting_it(
    trained_run, tmp_path
):
    """The README's form: ``test --config <run>/config.yaml`` with the run's fixed version
    lands in the run's own folder, whose config.yaml the fit wrote and nothing rewrites; two
    predictions without a logger leave no config.yaml where they ran."""
    run_dir = trained_run["run_dir"]
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    saved["trainer"]["logger"]["init_args"]["version"] = run_dir.name
    config = tmp_path / "fixed.yaml"
    config.write_text(yaml.safe_dump(saved))
    before = (run_dir / "config.yaml").read_bytes()
    best = next((run_dir / "checkpoints").glob("best_epoch*.ckpt"))
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        tested = main(["test", "--config", str(config), "--ckpt_path", str(best)])
        assert Path(tested.trainer.log_dir).resolve() == run_dir.resolve()
        patch.chdir(tmp_path)
        for name in ("a", "b"):
            main(["predict", "--config", str(config), "--ckpt_path", str(best),
                  "--trainer.logger", "false", "--trainer.default_root_dir", str(tmp_path),
                  "--prediction_writer.output", str(tmp_path / f"{name}.parquet")])  # fmt: skip
    assert (run_dir / "config.yaml").read_bytes() == before
    assert not (tmp_path / "config.yaml").exists()
    assert (tmp_path / "a.parquet").exists() and (tmp_path / "b.parquet").exists()


def test_the_readmes_test_command_lands_in_the_run_it_names(trained_run, capsys):
    """``test --config runs/<name>/version_0/config.yaml`` as the README writes it, the fit's
    config unchanged (its logger version null): the test's metrics go into version_0, and no
    version_1 appears beside it."""
    run_dir = trained_run["run_dir"]
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["trainer"]["logger"]["init_args"].get("version") is None
    best = next((run_dir / "checkpoints").glob("best_epoch*.ckpt"))
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        capsys.readouterr()
        tested = main(["test", "--config", str(run_dir / "config.yaml"), "--ckpt_path", str(best)])
        assert Path(tested.trainer.log_dir).resolve() == run_dir.resolve()
    # The printed metrics carry their units (Lightning's own table has none).
    printed = capsys.readouterr().out
    rmse = float(tested.trainer.callback_metrics["test_rmse"])
    assert re.search(rf"test_rmse +{rmse:.4f}  m\n", printed), printed
    assert re.search(r"test_r2 +-?[0-9.]+  1\n", printed) and "Test metric" not in printed
    assert sorted(p.name for p in run_dir.parent.iterdir()) == [run_dir.name]
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    assert "test_rmse" in events.Tags()["scalars"]


def test_fit_writes_config_checkpoints_plots_and_tensorboard_metrics(trained_run):
    run_dir = trained_run["run_dir"]
    assert run_dir.parent.parent == trained_run["work"] / "runs"
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["model"]["init_args"]["arch"] == "tiny"
    assert saved["early_stopping"]["patience_epochs"] == 20
    assert saved["trainer"]["max_epochs"] == 3
    names = sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    assert "last.ckpt" in names
    best = [n for n in names if n.startswith("best_epoch")]
    assert len(best) == 1 and "=" not in best[0] and "/" not in best[0]
    assert (run_dir / "residuals_val.png").stat().st_size > 10_000
    # The run folder's figure is the best checkpoint's epoch, not the last one's.
    from PIL import Image

    best_epoch = int(best[0].split("_")[1].removeprefix("epoch"))
    title = Image.open(run_dir / "residuals_val.png").text["Title"]
    assert title.endswith(f"epoch {best_epoch} (best so far)"), title

    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "images": 0})
    events.Reload()
    scalars = set(events.Tags()["scalars"])
    for stage in ("train", "val"):
        for metric in ("rmse", "rmse_x", "rmse_y", "rmse_z", "mae", "r2", "p95"):
            assert f"{stage}_{metric}" in scalars
    assert len(events.Scalars("val_rmse")) == 3  # one point per epoch: a learning curve
    assert [e.value for e in events.Scalars("lr")] == pytest.approx([0.01] * 3)
    assert len(events.Scalars("train_rmse")) == 3
    assert "val_residuals" in events.Tags()["images"]
    best_rmse = float(best[0].removesuffix(".ckpt").split("val_rmse")[1])
    assert events.Scalars("hp_metric")[-1].value == pytest.approx(best_rmse, abs=1e-4)
    # Written after every validation (the best so far): a killed fit still shows its best;
    # once per epoch, the end of training repeating nothing.
    so_far = [e.value for e in events.Scalars("hp_metric")]
    assert len(so_far) == 3 and all(b <= a + 1e-9 for a, b in itertools.pairwise(so_far))
    # Every scalar tag has its unit in the run's "units" text (stereo_lightning/tasks/tag_units.py).
    assert "units/text_summary" in events.Tags()["tensors"]
    units = events.Tensors("units/text_summary")[0].tensor_proto.string_val[0].decode()
    assert "| `<stage>_rmse` | m" in units
    missing = [tag for tag in scalars if tag != "epoch" and unit_of(tag) is None]
    assert not missing, f"tags without a unit: {missing}"
    # …and each chart says its unit itself: the tag's TensorBoard description.
    assert events.SummaryMetadata("val_rmse").summary_description.startswith("unit: m")
    assert events.SummaryMetadata("lr").summary_description.startswith("unit: learning rate")


def test_test_and_predict_from_the_checkpoint(trained_run, datasets, capsys):
    run_dir, config = trained_run["run_dir"], trained_run["config"]
    best = next((run_dir / "checkpoints").glob("best_epoch*.ckpt"))
    output = trained_run["work"] / "predictions.parquet"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        tested = main(["test", "--config", str(config), "--ckpt_path", str(best)])
        main(
            ["predict", "--config", str(config), "--ckpt_path", str(best),
             "--data.init_args.predict_split", "val_offline",
             "--prediction_writer.output", str(output)]
        )  # fmt: skip
        assert (Path(tested.trainer.log_dir) / "residuals_test.png").exists()
        assert "test_rmse" in tested.trainer.callback_metrics

        predictions = pq.read_table(output)
        assert predictions.schema.names == [
            "sample_id", "split", "x_pred", "y_pred", "z_pred", "x_true", "y_true", "z_true"
        ]  # fmt: skip
        manifest = read_manifest(datasets["tiny"])
        rows = manifest.filter(pc.equal(manifest["split"], "val_offline"))
        assert predictions["sample_id"].to_pylist() == rows["sample_id"].to_pylist()
        assert set(predictions["split"].to_pylist()) == {"val_offline"}
        np.testing.assert_allclose(predictions["x_true"], rows["x"], rtol=1e-6)

        # The checkpoint, reloaded outside the CLI, predicts the same numbers.
        task = PositionRegressionTask.load_from_checkpoint(best).eval()
        datamodule = tested.datamodule
        dataset = MemmapSplit(datamodule.arrays("val_offline"), "val_offline")
        images = datamodule.on_after_batch_transfer(dataset.__getitems__(range(4)), 0)["image"]
        with torch.no_grad():
            again = task(images).numpy()
        stored = np.stack([predictions[f"{a}_pred"].to_numpy() for a in "xyz"], axis=1)
        np.testing.assert_allclose(stored, again, rtol=1e-5, atol=1e-5)

        before = output.read_bytes()
        refused(
            capsys,
            ["predict", "--config", str(config), "--ckpt_path", str(best),
             "--prediction_writer.output", str(output)],
            "predictions.parquet exists",
        )  # fmt: skip
        assert output.read_bytes() == before


def test_checkpoint_of_another_architecture_is_refused_in_one_line(trained_run, capsys):
    best = next((trained_run["run_dir"] / "checkpoints").glob("best_epoch*.ckpt"))
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        refused(
            capsys,
            ["test", "--config", str(trained_run["config"]), "--ckpt_path", str(best),
             "--model.init_args.in_channels", "1", "--data.init_args.grayscale", "true"],
            "the checkpoint holds tiny@3x36x64, this model is tiny@1x36x64",
        )  # fmt: skip


def test_a_run_folder_of_another_config_is_not_overwritten(trained_run, capsys):
    run_dir = trained_run["run_dir"]
    before = (run_dir / "config.yaml").read_text()
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        refused(
            capsys,
            ["fit", "--config", str(trained_run["config"]), "--model.init_args.lr", "0.5",
             "--trainer.logger.init_args.version", run_dir.name],
            "already holds a run of another config",
        )  # fmt: skip
    assert (run_dir / "config.yaml").read_text() == before


def test_a_run_folder_reached_through_links_to_the_same_data_is_the_same_run(
    trained_run, datasets, tmp_path
):
    """A second checkout whose datasets and runs link to the same store resumes the run: its
    config spells the data root and the run folder by other paths to the same folders."""
    copy = trained_run["run_dir"].with_name("linked")
    shutil.copytree(trained_run["run_dir"], copy)
    other = tmp_path / "second-checkout"
    other.mkdir()
    (other / "datasets").symlink_to(datasets["tiny"].parent)
    (other / "runs").symlink_to((trained_run["work"] / "runs").resolve())
    saved = yaml.safe_load((copy / "config.yaml").read_text())
    saved["trainer"]["logger"]["init_args"]["version"] = copy.name  # as the pipelines name it
    (copy / "config.yaml").write_text(yaml.safe_dump(saved))
    logger = saved["trainer"]["logger"]["init_args"]
    runs_below = copy.parent.parent.resolve().relative_to((trained_run["work"] / "runs").resolve())
    logger.update(save_dir=str(other / "runs" / runs_below), version=copy.name)
    saved["data"]["init_args"]["root"] = str(other / "datasets" / datasets["tiny"].name)
    config = tmp_path / "linked.yaml"
    config.write_text(yaml.safe_dump(saved))
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(other)
        cli = main(["fit", "--config", str(config), "--ckpt_path",
                    str(copy / "checkpoints" / "last.ckpt")])  # fmt: skip
    assert Path(cli.trainer.log_dir).resolve() == copy.resolve()
    # Data elsewhere under the same name is another run's: still refused.
    moved = tmp_path / "moved"
    shutil.copytree(datasets["tiny"], moved / datasets["tiny"].name)
    saved["data"]["init_args"]["root"] = str(moved / datasets["tiny"].name)
    config.write_text(yaml.safe_dump(saved))
    with pytest.MonkeyPatch.context() as patch, pytest.raises(SystemExit):
        patch.chdir(other)
        main(["fit", "--config", str(config), "--ckpt_path",
              str(copy / "checkpoints" / "last.ckpt")])  # fmt: skip


def test_a_run_folder_whose_fit_died_before_its_first_epoch_takes_the_corrected_retry(
    trained_run,
):
    """A fit that died in its sanity check left its config.yaml and no checkpoint: nothing
    there to protect, so the retry under the corrected config trains into that folder."""
    died = trained_run["run_dir"].with_name("died-in-sanity-check")
    died.mkdir()
    (died / "config.yaml").write_text((trained_run["run_dir"] / "config.yaml").read_text())
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        main(["fit", "--config", str(trained_run["config"]), "--model.init_args.lr", "0.5",
              "--trainer.max_epochs", "1",
              "--trainer.logger.init_args.version", died.name])  # fmt: skip
    assert yaml.safe_load((died / "config.yaml").read_text())["model"]["init_args"]["lr"] == 0.5
    assert (died / "checkpoints" / "last.ckpt").is_file()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--model.init_args.bogus", "1"], "Option 'bogus' is not accepted"),
        (["--model.init_args.lr", "fast"], 'Parser key "lr"'),
        (["--trainer.max_epoch", "3"], "unrecognized arguments: --trainer.max_epoch"),
        (["--data.init_args.dataset_name", "cnn-12-50"], "holds dataset 'tiny', not 'cnn-12-50'"),
        (["--model.init_args.arch", "huge"], "unknown CNN 'huge'"),
        (["--model.init_args.lr", "-1"], "lr must be positive"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(datasets, tmp_path, monkeypatch, capsys, extra, match):
    monkeypatch.chdir(tmp_path)
    config = tiny_config(tmp_path, datasets["tiny"])
    refused(capsys, ["fit", "--config", str(config), *extra], match)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("*.ckpt"))


def test_unknown_key_in_a_config_file_is_one_line(datasets, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    config = yaml.safe_load(tiny_config(tmp_path, datasets["tiny"]).read_text())
    config["trainer"]["max_epoch"] = 3
    path = tmp_path / "typo.yaml"
    path.write_text(yaml.safe_dump(config))
    refused(capsys, ["fit", "--config", str(path)], "trainer.max_epoch")


@pytest.mark.slow
def test_ddp_on_two_cpu_processes_fits_and_predicts_every_sample_once(datasets, tmp_path):
    config = tiny_config(tmp_path, datasets["tiny"])
    ddp = ["--trainer.strategy", "ddp", "--trainer.devices", "2", "--trainer.accelerator", "cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}

    def run(*args):  # a real command line: DDP relaunches it once per rank
        command = [sys.executable, "-m", "stereo_lightning", *args]
        return subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True)

    result = run("fit", "--config", str(config), *ddp)
    assert result.returncode == 0, result.stderr[-3000:]
    best = next((tmp_path / "runs" / "tiny-tiny").glob("version_0/checkpoints/best_epoch*.ckpt"))
    output = tmp_path / "all.parquet"
    result = run(
        "predict", "--config", str(config), *ddp, "--ckpt_path", str(best),
        "--data.init_args.predict_split", "all", "--prediction_writer.output", str(output),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert pq.read_table(output)["sample_id"].to_pylist() == list(range(24))


def test_a_killed_fit_continues_from_last_ckpt_in_the_same_run_folder(datasets, tmp_path):
    """What `make reproduce` does after a kill: the same command with a fixed version and
    --ckpt_path last continues from the last finished epoch in the same folder (the best
    checkpoint and the early-stopping state come back with it)."""
    config = tiny_config(tmp_path, datasets["tiny"])
    fixed = ["--trainer.logger.init_args.version", "run1"]
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(tmp_path)
        first = main(["fit", "--config", str(config), *fixed, "--trainer.max_epochs", "2"])
        run_dir = tmp_path / first.trainer.log_dir
        last = run_dir / "checkpoints" / "last.ckpt"
        assert torch.load(last, weights_only=False)["epoch"] == 1  # refreshed every epoch
        wait = first.trainer.early_stopping_callback.wait_count
        again = main(
            ["fit", "--config", str(config), *fixed, "--trainer.max_epochs", "3",
             "--ckpt_path", "last"]
        )  # fmt: skip
    assert tmp_path / again.trainer.log_dir == run_dir
    assert again.trainer.current_epoch == 3 and torch.load(last, weights_only=False)["epoch"] == 2
    assert again.trainer.early_stopping_callback.wait_count in (0, wait + 1)
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    assert [e.step for e in events.Scalars("val_rmse")] == sorted(
        {e.step for e in events.Scalars("val_rmse")}
    )
    assert len({e.step for e in events.Scalars("val_rmse")}) == 3


def test_training_precision_defaults_to_the_cpus_and_is_saved(datasets, tmp_path, monkeypatch):
    from stereo_lightning.tasks import cli as cli_module

    monkeypatch.chdir(tmp_path)
    config = tiny_config(tmp_path, datasets["tiny"])
    monkeypatch.setattr(cli_module, "default_trainer_precision", lambda: "bf16-mixed")
    run = main(["fit", "--config", str(config), "--trainer.max_epochs", "1"])
    assert run.trainer.precision == "bf16-mixed"
    saved = yaml.safe_load((tmp_path / run.trainer.log_dir / "config.yaml").read_text())
    assert saved["trainer"]["precision"] == "bf16-mixed"
    explicit = main(
        ["fit", "--config", str(config), "--trainer.max_epochs", "1",
         "--trainer.precision", "32-true"]
    )  # fmt: skip
    assert explicit.trainer.precision == "32-true"


@pytest.mark.parametrize("kind", ["missing", "truncated", "garbage"])
@pytest.mark.parametrize("subcommand", ["fit", "test", "predict"])
def test_a_bad_checkpoint_file_is_one_line(trained_run, tmp_path, capsys, kind, subcommand):
    best = next((trained_run["run_dir"] / "checkpoints").glob("best_epoch*.ckpt"))
    bad = tmp_path / "bad.ckpt"
    if kind == "truncated":
        bad.write_bytes(best.read_bytes()[:1000])
    elif kind == "garbage":
        bad.write_bytes(b"not a checkpoint at all" * 10)
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        refused(
            capsys,
            [subcommand, "--config", str(trained_run["config"]), "--ckpt_path", str(bad)],
            "no such file" if kind == "missing" else "not a PyTorch checkpoint",
        )


def test_a_read_only_runs_folder_is_one_line(datasets, tmp_path, monkeypatch, capsys):
    import os

    if os.geteuid() == 0:
        # root writes through permission bits: stand in for a read-only folder with a file
        # where the runs folder should be (mkdir fails with ENOTDIR, not a write errno), so
        # patch the logger's folder creation instead.
        import errno

        import lightning.fabric.utilities.cloud_io as cloud_io

        def refuse(*args, **kwargs):
            raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "runs"))

        monkeypatch.setattr(cloud_io, "_is_dir", lambda *a, **k: False)
        monkeypatch.setattr(os, "makedirs", refuse)
    else:
        (tmp_path / "runs").mkdir()
        (tmp_path / "runs").chmod(0o500)
    monkeypatch.chdir(tmp_path)
    config = tiny_config(tmp_path, datasets["tiny"])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "--config", str(config), "--trainer.max_epochs", "1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: cannot write") and "Permission denied" in err[-1]
    assert not any("Traceback" in line for line in err)


def test_a_resumed_fit_ends_where_the_uninterrupted_one_does(datasets, tmp_path):
    """Killed after an epoch and continued with --ckpt_path last: the same weights, to float
    tolerance, as three epochs in one go (the shuffle's and the mirror's random state travel
    in the checkpoint)."""
    config = tiny_config(tmp_path, datasets["tiny"])
    mirror = ["--data.init_args.mirror", "true"]

    def weights(version: str, *extra):
        with pytest.MonkeyPatch.context() as patch:
            patch.chdir(tmp_path)
            version_args = ["--trainer.logger.init_args.version", version]
            cli = main(["fit", "--config", str(config), *mirror, *version_args, *extra])
        return {k: v.clone() for k, v in cli.model.state_dict().items()}

    straight = weights("straight", "--trainer.max_epochs", "3")
    weights("resumed", "--trainer.max_epochs", "1")
    resumed = weights("resumed", "--trainer.max_epochs", "3", "--ckpt_path", "last")
    for name, value in straight.items():
        torch.testing.assert_close(resumed[name], value, rtol=1e-5, atol=1e-6, msg=name)


def test_a_truncated_manifest_shard_is_one_line(tmp_path, monkeypatch, capsys):
    root = write_fake_dataset(tmp_path / "cut", name="cut", size=SMALL)
    shard = sorted((root / "manifest").glob("shard-*.parquet"))[-1]
    shard.write_bytes(shard.read_bytes()[:100])
    monkeypatch.chdir(tmp_path)
    refused(capsys, ["fit", "--config", str(tiny_config(tmp_path, root))], "manifest")


def test_a_kill_during_a_checkpoint_write_leaves_last_ckpt_whole(trained_run, monkeypatch):
    from stereo_lightning.tasks.callbacks import AtomicModelCheckpoint

    last = trained_run["run_dir"] / "checkpoints" / "last.ckpt"
    before = last.read_bytes()
    trainer = trained_run["cli"].trainer

    def killed_mid_write(filepath, weights_only=False):
        Path(filepath).write_bytes(before[: len(before) // 3])
        raise KeyboardInterrupt  # stands for SIGKILL: nothing after it runs

    monkeypatch.setattr(trainer, "save_checkpoint", killed_mid_write)
    callback = AtomicModelCheckpoint(dirpath=str(last.parent))
    with pytest.raises(KeyboardInterrupt):
        callback._save_checkpoint(trainer, str(last))
    assert last.read_bytes() == before


def test_a_second_fit_into_a_run_folder_in_use_is_refused(datasets, tmp_path, capsys):
    import subprocess
    import sys

    from tests.helpers import REPO

    config = tiny_config(tmp_path, datasets["tiny"])
    run_dir = tmp_path / "runs" / "tiny-tiny" / "shared"
    # Another process training into the folder: it holds the run's lock until it is killed.
    hold = ("import sys, time\nfrom stereo_lightning.dataset.lock import FolderLock\n"
            "FolderLock(sys.argv[1], 'trained').acquire()\nprint('held', flush=True)\n"
            "time.sleep(60)\n")  # fmt: skip
    holder = subprocess.Popen([sys.executable, "-c", hold, str(run_dir / ".fit.lock")],
                              cwd=REPO, stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.MonkeyPatch.context() as patch:
            patch.chdir(tmp_path)
            refused(capsys, ["fit", "--config", str(config), "--trainer.max_epochs", "1",
                             "--trainer.logger.init_args.version", "shared"],
                    f"is being trained by process {holder.pid}")  # fmt: skip
        assert not list(run_dir.glob("events.*")) and not (run_dir / "checkpoints").exists()
    finally:
        holder.kill()
        holder.wait()
    with pytest.MonkeyPatch.context() as patch:  # the holder gone, its lock is free at once
        patch.chdir(tmp_path)
        main(["fit", "--config", str(config), "--trainer.max_epochs", "1",
              "--trainer.logger.init_args.version", "shared"])  # fmt: skip
    assert (run_dir / "checkpoints" / "last.ckpt").exists() and not (run_dir / ".fit.lock").exists()


def test_predictions_are_never_written_over_the_commands_own_inputs(trained_run, capsys):
    """The checkpoint, the config and a dataset's manifest are refused as the output, before
    the Trainer starts: each is what predicting reads."""
    best = next((trained_run["run_dir"] / "checkpoints").glob("best_epoch*.ckpt"))
    config = trained_run["config"]
    shard = sorted((Path(yaml.safe_load(config.read_text())["data"]["init_args"]["root"])
                    / "manifest").glob("*.parquet"))[0]  # fmt: skip
    for output, match in ((best, "checkpoint"), (config, "is the input"), (shard, "dataset")):
        before = output.read_bytes()
        with pytest.MonkeyPatch.context() as patch:
            patch.chdir(trained_run["work"])
            refused(
                capsys,
                ["predict", "--config", str(config), "--ckpt_path", str(best),
                 "--prediction_writer.output", str(output),
                 "--prediction_writer.overwrite", "true"],
                match,
            )  # fmt: skip
        assert output.read_bytes() == before


def test_predicting_into_a_read_only_folder_is_one_line_before_the_trainer(trained_run, capsys):
    import os

    best = next((trained_run["run_dir"] / "checkpoints").glob("best_epoch*.ckpt"))
    read_only = trained_run["work"] / "read-only"
    read_only.mkdir(exist_ok=True)
    real_access = os.access

    def access(path, mode, *args, **kwargs):  # as a read-only mount answers, even to root
        if Path(path) == read_only and mode & os.W_OK:
            return False
        return real_access(path, mode, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(trained_run["work"])
        patch.setattr(os, "access", access)
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_info:
            main(["predict", "--config", str(trained_run["config"]), "--ckpt_path", str(best),
                  "--prediction_writer.output", str(read_only / "p.parquet")])  # fmt: skip
    assert exit_info.value.code == 2
    said = [line for line in capsys.readouterr().err.strip().splitlines()
            if not line.startswith("Seed set to")]  # fmt: skip
    assert len(said) == 1 and "is not writable" in said[0], said
    assert not list(read_only.iterdir())

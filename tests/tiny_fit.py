"""One tiny fit through the training CLI, for tests that need a real run folder."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml


def fit_config(base: Path, config: dict, name: str = "tiny") -> dict:
    """Write ``config`` beside ``base``, fit it there on one thread; returns the config path,
    the CLI, the run folder and its best checkpoint."""
    from stereo_lightning.tasks.cli import main

    path = base / f"{name}.yaml"
    path.write_text(yaml.safe_dump(config))
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(base)
        patch.setattr("sys.argv", ["stereo_lightning"])  # pytest's own flags are not ours
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # two OpenMP threads on a shared 2-core machine crawl
        try:
            cli = main(["fit", "--config", str(path)])
        finally:
            torch.set_num_threads(threads)
    run_dir = base / cli.trainer.log_dir
    best = next(run_dir.glob("checkpoints/best_*.ckpt"))
    return {"base": base, "config": path, "cli": cli, "run_dir": run_dir, "ckpt": best}


def fit_tiny_cnn(base: Path, data: Path, max_epochs: int = 1, **data_args) -> dict:
    """fit_config of the tiny CNN (64×36, lr 0.01, batches of 4) on the fake pair set at
    ``data`` (``data_args``: more of the DataModule's init args), with ``data`` in the answer."""
    run = fit_config(base, {
        "model": {"class_path": "stereo_lightning.tasks.PositionRegressionTask",
                  "init_args": {"arch": "tiny", "input_size": [64, 36], "lr": 0.01}},
        "data": {"class_path": "stereo_lightning.data.datamodules.StereoPairDataModule",
                 "init_args": {"root": str(data), **data_args, "batch_size": 4}},
        "trainer": {"max_epochs": max_epochs, "enable_progress_bar": False},
    })  # fmt: skip
    return {**run, "data": data}

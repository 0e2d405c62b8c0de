"""The README's scale-out commands, run for real under a one-node Slurm on this machine
(opt-in: `make test-slurm` installs Slurm and MUNGE from Debian and runs this file).

A job array over two render shards fills one dataset folder byte for byte as one process
renders it; a two-process CPU DDP fit through ``srun`` takes its ranks from Slurm and logs
every metric once. The cluster's daemons are stopped afterwards, whatever happened.
"""

from __future__ import annotations

import sys

import pytest
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from stereo_lightning.dataset.manifest import read_manifest
from tests.helpers import REPO, run_python
from tests.scaleout.local_slurm import LocalSlurm, missing_programs

pytestmark = pytest.mark.slow

RENDER_SCRIPT = REPO / "scripts" / "slurm" / "render-shards.sbatch"
FIT_SCRIPT = REPO / "scripts" / "slurm" / "fit-ddp.sbatch"
CONFIG = REPO / "configs" / "render" / "cnn-12-20-bg-rot-boom-small.yaml"
NAME = "cnn-12-20-bg-rot-boom-small"
TINY = ["--count", "24", "--resolution", "64x36"]
EPOCHS = 2


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    missing = missing_programs()
    if missing:
        pytest.skip(f"Slurm is not installed ({', '.join(missing)}): `make test-slurm` installs it")
    cluster = LocalSlurm(tmp_path_factory.mktemp("slurm"))
    try:
        cluster.start()
        yield cluster
    finally:
        cluster.stop()
        assert cluster.running_pids() == [], "a daemon outlived the tests"


def job_env() -> dict[str, str]:
    return {"PYTHON": sys.executable, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def sharded(slurm, tmp_path_factory):
    """The README's job array, two tasks, one folder."""
    out = tmp_path_factory.mktemp("render") / NAME
    logs = out.parent / "render-%a.out"
    result = slurm.sbatch_wait(
        "--array=0-1", "--cpus-per-task=1", f"--output={logs}",
        str(RENDER_SCRIPT), str(CONFIG), str(out), *TINY,
        cwd=REPO, env=job_env(),
    )  # fmt: skip
    task_logs = "\n".join(p.read_text()[-2000:] for p in sorted(out.parent.glob("render-*.out")))
    assert result.returncode == 0, f"{result.stderr}\n{task_logs}\n{slurm.logs()}"
    return out


def files(root):
    return {
        p.relative_to(root): p.read_bytes()
        for p in sorted((root / "images").rglob("*.png"))
        if not p.name.startswith(".")
    }


def test_the_render_array_fills_one_dataset_as_one_process_renders_it(sharded, tmp_path):
    shards = sorted(p.name for p in (sharded / "manifest").glob("*.parquet"))
    assert shards == ["shard-00000-of-00002.parquet", "shard-00001-of-00002.parquet"], shards
    together = tmp_path / NAME
    result = run_python(
        [str(REPO / "blender" / "render_sequences.py"), "--config", str(CONFIG),
         "--out", str(together), *TINY],
        timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert read_manifest(sharded, NAME).to_pylist() == read_manifest(together, NAME).to_pylist()
    first, second = files(together), files(sharded)
    assert len(first) == 48 and first == second, "the shards' images differ from one render's"
    for name in ("receiver_points.npy", "receiver_points.ply"):
        assert (sharded / name).read_bytes() == (together / name).read_bytes(), name


def test_a_ddp_fit_through_srun_takes_its_ranks_from_slurm_and_logs_once(slurm, sharded, tmp_path):
    config = tmp_path / "ddp.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "model": {
                    "class_path": "stereo_lightning.tasks.PositionRegressionTask",
                    "init_args": {"arch": "tiny", "input_size": [64, 36], "lr": 0.01},
                },
                "data": {
                    "class_path": "stereo_lightning.data.datamodules.StereoPairDataModule",
                    "init_args": {"root": str(sharded), "dataset_name": NAME, "batch_size": 4},
                },
                "trainer": {
                    "max_epochs": EPOCHS,
                    "accelerator": "cpu",
                    "enable_progress_bar": False,
                    "log_every_n_steps": 1,
                    "logger": {
                        "class_path": "lightning.pytorch.loggers.TensorBoardLogger",
                        "init_args": {
                            "save_dir": str(tmp_path / "runs"),
                            "name": "ddp",
                            "version": "run",
                        },
                    },
                },
            }
        )
    )
    log = tmp_path / "fit.out"
    result = slurm.sbatch_wait(
        "--nodes=1", "--ntasks-per-node=2", "--cpus-per-task=1", f"--output={log}",
        str(FIT_SCRIPT), "--config", str(config),
        cwd=REPO, env=job_env(),
    )  # fmt: skip
    output = log.read_text() if log.exists() else ""
    assert result.returncode == 0, f"{result.stderr}\n{output[-4000:]}\n{slurm.logs()}"
    # One process per Slurm task, each told its rank by Slurm: Lightning launched nothing more.
    for member in ("GLOBAL_RANK: 0, MEMBER: 1/2", "GLOBAL_RANK: 1, MEMBER: 2/2"):
        assert output.count(member) == 1, output[-4000:]
    run_dir = tmp_path / "runs" / "ddp" / "run"
    event_files = list(run_dir.glob("events.out.tfevents.*"))
    assert len(event_files) == 1, "only rank 0 writes the run's events"
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    for tag in ("val_rmse", "hp_metric"):
        steps = [event.step for event in events.Scalars(tag)]
        assert len(steps) == EPOCHS and len(set(steps)) == EPOCHS, (tag, steps)
    assert len(list((run_dir / "checkpoints").glob("best_epoch*.ckpt"))) == 1
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()

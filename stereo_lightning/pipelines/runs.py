"""The steps every job is made of, over one ``Settings``: render, fit, predict, SGBM + ICP and
evaluate, each a public command run as a child process (``pipelines.steps``), and what their
folders say afterwards.

A step whose result exists is skipped; a killed render continues with ``--resume``; a killed fit
continues from its run folder's ``last.ckpt`` (the last finished epoch, with the same best
checkpoint and early-stopping state), under the precision it began with. A fit or a render is
held by one job at a time (``machine.joblock``), so two jobs sharing a folder never run it twice.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from stereo_lightning.errors import InputError
from stereo_lightning.machine.joblock import held
from stereo_lightning.pipelines.formatting import label_of
from stereo_lightning.pipelines.steps import (
    classical_command,
    evaluate_command,
    fit_command,
    newest,
    predict_command,
    predictions_current,
    render_args,
    run_step,
)

RUN_VERSION = "run"  # one fixed run folder per model, so a rerun continues it
FIT_DONE = "fit.done"


@dataclass(frozen=True)
class Scale:
    """What one SCALE renders and trains: render configs (configs/render/<name>.yaml) and
    training recipes (configs/train/model/<recipe>.yaml). Counts of None keep the render
    config's."""

    pairs_config: str
    sequences_config: str
    cnn_recipe: str
    rnn_recipe: str
    pairs_count: int | None = None
    sequences_count: int | None = None
    cnn_max_epochs: int = 100
    rnn_max_epochs: int = 100
    patience_epochs: int = 20
    learning_curve_fractions: tuple[float, ...] = (1 / 16, 1 / 4)
    rnn_extra: tuple[str, ...] = ()
    pose_recipe: str | None = None  # the 6-DoF row: position, attitude and σ
    pose_max_epochs: int = 100
    keypoint_recipe: str | None = None  # beyond the thesis: key points and the hybrid
    keypoint_max_epochs: int = 100
    keypoint_finish: str | None = None  # the hybrid again, finished on the pairs at this size
    # The thesis's models (its CNNs, the CNN-LSTM, the learning curve, SGBM + ICP beside them)
    # on other renders of the same poses, where given: the thesis's image pipeline.
    thesis_pairs_config: str | None = None
    thesis_sequences_config: str | None = None


SCALES = {
    # 5,000 pairs (3,251 train) and 1,500 sequences (1,147 train) at 320×180. To fit two
    # CNN recipes, the learning curve and the CNN-LSTM into about 2 hours on 2 cores, fits
    # stop after 10 epochs without a better validation RMSE (the thesis: 20) and at 40 epochs
    # (CNN) or 12 (CNN-LSTM: 3 with its CNN frozen, then 2.5 min an epoch on the AMX
    # machine); docs/reproduction.md says what that costs.
    "medium": Scale(
        "cnn-12-20-bg-rot-boom-medium",
        "rnn-12-20-medium",
        "yolo",
        "transfer-train-warmup",
        # As the thesis made its images: rendered at 640 × 360 and scaled down to the CNNs'
        # 320 × 180 (make gap: ×0.90 [0.87, 0.93] on the CNN's RMSE against the native render).
        thesis_pairs_config="cnn-12-20-bg-rot-boom-medium-640",
        thesis_sequences_config="rnn-12-20-medium-640",
        pose_recipe="pose-yolo",
        pose_max_epochs=30,  # the allocentric head still improved at epoch 14 of 20 (docs/pose.md)
        keypoint_recipe="keypoint",
        keypoint_max_epochs=60,  # early stopping chose epoch 24 of 35 on all 3,251 pairs
        keypoint_finish="640x360",
        cnn_max_epochs=40,
        rnn_max_epochs=12,
        patience_epochs=10,
    ),
    # Minutes, for tests: the pipeline, not the numbers.
    "small": Scale(
        "cnn-12-20-bg-rot-boom-small",
        "rnn-12-20-small",
        "yolo-quick",
        "transfer-train-warmup-quick",
        pose_recipe="pose-yolo-quick",
        pose_max_epochs=2,
        keypoint_recipe="keypoint-quick",
        keypoint_max_epochs=2,
        keypoint_finish="640x360",
        pairs_count=96,
        sequences_count=40,
        cnn_max_epochs=2,
        rnn_max_epochs=2,
        patience_epochs=2,
        learning_curve_fractions=(1 / 4,),
        rnn_extra=("--model.init_args.cnn_warmup_epochs", "1"),
    ),
}


@dataclass
class Settings:
    scale_name: str
    scale: Scale
    seed: int | None
    out: Path
    runs: Path
    datasets: Path
    workers: int
    timings: dict[str, float] = field(default_factory=dict)
    pose: bool = False  # the 6-DoF row beyond the thesis (make reproduce POSE=1)
    keypoints: bool = False  # key points and the hybrid (make reproduce KEYPOINTS=1)
    program: str = "reproduce"  # the job whose steps these are, as its progress lines name it
    # Where a job merges the records of each part as it finishes (a long run's early parts
    # then count even if it is stopped before its end); None: at the end only, or not at all.
    bench_out: Path | None = None

    @property
    def suffix(self) -> str:
        return "" if self.seed is None else f"-seed{self.seed}"

    def dataset(self, config_name: str) -> Path:
        return self.datasets / f"{config_name}{self.suffix}"

    def log(self, name: str) -> Path:
        return self.out / "logs" / f"{name}.log"


TIMINGS = "timings.json"  # every step's seconds, summed over the invocations that ran it


def step(s: Settings, name: str, args: list[str], log: str) -> None:
    path = s.out / TIMINGS
    if not s.timings and path.exists():
        s.timings.update(json.loads(path.read_text()))
    seconds = run_step(name, args, s.log(log), s.program)
    s.timings[name] = s.timings.get(name, 0.0) + seconds
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(s.timings, indent=2) + "\n")


def render(s: Settings, config_name: str, count: int | None) -> Path:
    out = s.dataset(config_name)
    extra = [] if count is None else ["--count", str(count)]
    extra += [] if s.seed is None else ["--seed", str(s.seed)]
    args = render_args(f"configs/render/{config_name}.yaml", out, s.workers, extra)
    with held(out, f"render {out.name}", s.program):
        step(s, f"render {out.name}", args, f"render-{out.name}")
    return out


def fit(s: Settings, name: str, recipe: str, data: Path, epochs: int, extra=()) -> Path:
    """Fit one recipe (configs/train/model/<recipe>.yaml) on ``data`` into runs/<name>/run;
    continues from last.ckpt after a kill. Returns the run folder. A run folder begun on
    another dataset (a job whose render config changed) is refused in one line: neither kept
    as this data's fit nor continued on it."""
    run_dir = s.runs / name / RUN_VERSION
    check_trained_on(run_dir, data)
    if (run_dir / FIT_DONE).exists():
        return run_dir
    with held(s.runs / name, f"train {name}", s.program):
        if not (run_dir / FIT_DONE).exists():  # the job that held it may have finished it
            _fit_while_held(s, name, recipe, data, epochs, extra)
    return run_dir


def _fit_while_held(s: Settings, name: str, recipe: str, data: Path, epochs: int, extra=()) -> None:
    run_dir = s.runs / name / RUN_VERSION
    patience = ["--early_stopping.patience_epochs", str(s.scale.patience_epochs)]
    args = fit_command(
        f"configs/train/model/{recipe}.yaml", data, save_dir=s.runs, name=name, version=RUN_VERSION,
        dataset_name=dataset_name(data), max_epochs=epochs, extra=[*patience, *extra],
    )  # fmt: skip
    last = run_dir / "checkpoints" / "last.ckpt"
    if last.exists():
        args += ["--ckpt_path", str(last)]
        # A fit continued on the other machine type keeps the precision it began with (the
        # default follows the CPU: bf16 with AMX, fp32 without), so one run is one precision.
        began = saved_precision(run_dir)
        args += [] if began is None else ["--trainer.precision", began]
    step(s, f"train {name}", args, f"fit-{name}")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / FIT_DONE).write_text(time.strftime("%Y-%m-%dT%H:%M:%S\n"))


def saved_config(run_dir: Path) -> dict | None:
    """The config a run folder's fit saved as it began (LightningCLI's config.yaml); None
    where it has none."""
    import yaml

    path = Path(run_dir) / "config.yaml"
    return (yaml.safe_load(path.read_text()) or {}) if path.is_file() else None


def saved_precision(run_dir: Path) -> str | None:
    """The trainer precision a run folder's saved config records, if it has one."""
    config = saved_config(run_dir)
    if config is None:
        return None
    precision = (config.get("trainer") or {}).get("precision")
    return None if precision is None else str(precision)


def best_checkpoint(run_dir: Path) -> Path:
    return newest("checkpoints/best_*.ckpt", run_dir)


def predict(s: Settings, name: str, run_dir: Path, extra=()) -> Path:
    """Predictions of the run's best checkpoint (its own test split unless ``extra`` says)."""
    predictions = s.out / "predictions" / f"{name}.parquet"
    checkpoint = best_checkpoint(run_dir)
    if predictions_current(predictions, checkpoint):
        return predictions
    args = predict_command(checkpoint, None, None, predictions, s.out / "predict" / name, True)
    step(s, f"predict {name}", [*args, *extra], f"predict-{name}")
    return predictions


def classical(s: Settings, data: Path, name: str, last_frames: bool = False) -> Path:
    predictions = s.out / "predictions" / f"{name}.parquet"
    if not predictions.exists() or not has_attitude(predictions):  # older files lack ICP's
        args = classical_command(data, predictions, overwrite=True, last_frames=last_frames)
        step(s, f"SGBM + ICP on {data.name}", args, f"classical-{name}")
    return predictions


def has_attitude(predictions: Path) -> bool:
    import pyarrow.parquet as pq

    return "roll_pred" in pq.read_schema(predictions).names


def evaluate(s: Settings, data: Path, entries: list[tuple[str, Path]], extra=()) -> dict:
    out = s.out / data.name
    args = evaluate_command(data, out, entries, extra=extra)
    step(s, f"evaluate on {data.name}", args, f"evaluate-{data.name}")
    return json.loads((out / "report.json").read_text())


def dataset_name(data: Path) -> str:
    return json.loads((Path(data) / "dataset.json").read_text())["name"]


def trained_on(run_dir: Path) -> str | None:
    """The dataset a run folder's fit was begun on (its saved config's data.init_args.
    dataset_name); None where it holds no such config, or one that cannot be read."""
    import yaml

    try:
        config = saved_config(run_dir) or {}
    except (OSError, yaml.YAMLError):
        return None
    found = (config.get("data") or {}).get("init_args") or {}
    return found.get("dataset_name") if isinstance(found, dict) else None


def check_trained_on(run_dir: Path, data: Path) -> None:
    """Refuse a run folder begun on another dataset than ``data``."""
    began, wanted = trained_on(run_dir), dataset_name(data)
    if began is not None and began != wanted:
        raise InputError(f"{run_dir}: trained on {began}, not {wanted}; move it away (or pass "
                         "another --runs) to train on this data")  # fmt: skip


# -- what the runs and the data say -----------------------------------------------------------
def last_frame_args(sequences: Path, split: str = "test", every_frame: bool = False) -> list[str]:
    """predict's overrides that run a pair model on the last frame of each sequence of
    ``split`` (the frame the CNN-LSTM is scored on), or on ``every_frame``."""
    return [
        "--data.init_args.root", str(sequences),
        "--data.init_args.dataset_name", dataset_name(sequences),
        "--data.init_args.last_frame_only", "false" if every_frame else "true",
        "--data.init_args.predict_split", split,
    ]  # fmt: skip


NO_MIRROR = ["--data.init_args.mirror", "false"]  # a mirroring CNN predicts on the frames as seen


def run_summary(run_dir: Path) -> dict:
    """Best epoch, epochs run and precision of a finished fit, from its folder."""
    import yaml

    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    best = best_checkpoint(run_dir).name  # best_epoch012_val_rmse1.2345.ckpt
    epoch = int(best.split("_")[1].removeprefix("epoch"))
    val_rmse = float(best.removesuffix(".ckpt").split("val_rmse")[1])
    metrics = run_dir / "metrics.json"
    summary = {
        "best_epoch": epoch,
        "best_val_rmse_m": val_rmse,
        "precision": str(config["trainer"].get("precision")),
        "train_fraction": float(config["data"]["init_args"].get("train_fraction", 1.0)),
    }
    if metrics.exists():
        summary.update(json.loads(metrics.read_text()))
    return summary


def split_size(data: Path, split: str) -> int:
    """Samples (sequences for a sequence set) of one split, from the manifest."""
    from stereo_lightning.dataset import Dataset

    table = Dataset(data).manifest(["sample_id", "sequence_id", "split"])
    names = table["split"].to_pylist()
    ids = [
        s for s, name in zip(table["sequence_id"].to_pylist(), names, strict=True) if name == split
    ]
    return len(set(ids))


# The CNN recipes trained at every scale: the thesis's, and the same with left–right mirroring
# (stereo_lightning.data.datamodules.mirror_left_right), which doubles what the train split
# shows the network and keeps every label exact. The CNN-LSTM starts from the one with the
# lower validation RMSE; the test split only reports.
RECIPES = {
    "thesis": (label_of("yolo-thesis"), ()),
    "mirror": (label_of("yolo-mirror"), ("--data.init_args.mirror", "true")),
}


# make gap's fit names, which make curve's fits share: the same recipe, seed and data.
def cnn_fit_name(variant_key: str, fraction: float) -> str:
    return f"{variant_key}-train{fraction:.4f}"


def lstm_fit_name(variant_key: str, fraction: float, cnn_fraction: float) -> str:
    """The CNN-LSTM on ``fraction`` of the sequences from the CNN fitted on ``cnn_fraction``
    of the pairs. From the whole-split CNN the name is make curve's, whose CNN-LSTMs all start
    there: one name, one run."""
    name = f"cnn-lstm-{cnn_fit_name(variant_key, fraction)}"
    return name if cnn_fraction == 1 else f"{name}-cnn{cnn_fraction:.4f}"


# The CNN-LSTM's epoch cap in make gap and make curve, so the fitted rig's whole-split
# CNN-LSTM is one run that both jobs share (an epoch of it costs several of the CNN's).
LSTM_MAX_EPOCHS = 30

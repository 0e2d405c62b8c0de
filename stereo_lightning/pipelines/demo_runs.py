"""The demo's steps, shared by ``make demo`` and ``make demo-seeds``: its renders, and its
learned models fitted, predicted and scored on them.

Unlike the reproduction's steps (``pipelines.runs``), a fit writes a new ``version_<n>`` folder,
a learned model's steps are skipped by its prediction file alone, and a rerun's log is that
run's alone: the demo is minutes, so it needs no locks and no resumed fits.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from stereo_lightning.pipelines.steps import (
    evaluate_command,
    fit_command,
    newest,
    predict_command,
    render_args,
    run_step,
)

# The CNN learns on pairs with the boom because the sequences its CNN-LSTM inherits it for
# have the boom (thesis 4.2.2).
SPHERE, PAIRS, SEQUENCES = "sphere-small", "cnn-12-20-bg-rot-boom-small", "rnn-12-20-small"
CNN_LABEL, CNN_LAST_FRAME_LABEL = "YOLO-inspired CNN", "YOLO-inspired CNN, last frame"
LSTM_LABEL = "CNN-LSTM Transfer-train"


@dataclass
class Settings:
    out: Path
    runs: Path
    datasets: Path
    cnn_epochs: int
    rnn_epochs: int
    workers: int
    svr_args: list[str]
    seed: int = 0  # the training seed of both fits (seed_everything)


def run(step: str, args: list[str], log: Path) -> float:
    """Run one step, its output into a log file; a failure stops the demo with its tail."""
    if log.exists():
        log.unlink()  # a rerun's log is that run's alone
    return run_step(step, args, log, program="demo")


def render(name: str, s: Settings, timings: dict) -> Path:
    out = s.datasets / name
    args = render_args(f"configs/render/{name}.yaml", out, s.workers)
    timings[f"render {name}"] = run(f"render {name}", args, s.out / "logs" / f"render-{name}.log")
    return out


def train(
    config: str, data: Path, name: str, s: Settings, epochs: int, timings: dict, extra=()
) -> Path:
    """Fit, then predict the test split with the best checkpoint; returns the predictions."""
    predictions = s.out / "predictions" / f"{name}.parquet"
    if predictions.exists():
        return predictions
    extra = [*extra, "--seed_everything", str(s.seed)]
    fit = fit_command(config, data, save_dir=s.runs, name=name, max_epochs=epochs, extra=extra)
    timings[f"train {name}"] = run(f"train {name}", fit, s.out / "logs" / f"fit-{name}.log")
    run_dir = newest(f"{name}/version_*", s.runs)
    best = newest("checkpoints/best_*.ckpt", run_dir)
    # No logger: the predict run's own config lands in its own folder, not in a training run.
    predict = predict_command(best, None, None, predictions, s.out / name)
    run(f"predict {name}", predict, s.out / "logs" / f"predict-{name}.log")
    return predictions


@dataclass(frozen=True)
class Learned:
    """The demo's learned models: prediction files and the checkpoints they came from."""

    cnn: Path  # the CNN on the test pairs
    cnn_last_frame: Path  # the same CNN on each test sequence's last frame
    lstm: Path
    cnn_checkpoint: Path
    lstm_checkpoint: Path


def train_learned(pairs: Path, sequences: Path, s: Settings, timings: dict) -> Learned:
    """The YOLO-inspired CNN on the pairs, the Transfer-train CNN-LSTM from it on the
    sequences, and the CNN on the sequences' last frames: the baseline the CNN-LSTM must beat
    to earn its frames."""
    cnn = train("configs/train/model/yolo-quick.yaml", pairs, "yolo", s, s.cnn_epochs, timings)
    cnn_checkpoint = newest("checkpoints/best_*.ckpt", newest("yolo/version_*", s.runs))
    lstm = train(
        "configs/train/model/transfer-train-warmup-quick.yaml", sequences, "cnn-lstm", s,
        s.rnn_epochs, timings, extra=["--model.init_args.cnn_checkpoint", str(cnn_checkpoint)],
    )  # fmt: skip
    lstm_checkpoint = newest("checkpoints/best_*.ckpt", newest("cnn-lstm/version_*", s.runs))
    last_frame = s.out / "predictions" / "yolo-last-frame.parquet"
    if not last_frame.exists():
        args = predict_command(cnn_checkpoint, sequences, "test", last_frame, s.out / "yolo")
        args += ["--data.init_args.last_frame_only", "true"]
        run("predict CNN on the sequences' last frames", args,
            s.out / "logs" / "predict-yolo-last-frame.log")  # fmt: skip
    return Learned(cnn, last_frame, lstm, cnn_checkpoint, lstm_checkpoint)


def evaluate(data: Path, entries: list[tuple[str, Path]], s: Settings) -> dict:
    out = s.out / data.name
    args = evaluate_command(data, out, entries)
    run(f"evaluate on {data.name}", args, s.out / "logs" / f"evaluate-{data.name}.log")
    return json.loads((out / "report.json").read_text())


def overall(reports: dict, dataset: str, label: str) -> dict:
    return next(m for m in reports[dataset]["models"] if m["label"] == label)["overall"]


def lstm_beats(reports: dict) -> tuple[bool, bool]:
    """Whether the CNN-LSTM beat its own CNN on the same last frames, and the test split's
    mean (R² > 0): it earns its frames where both hold."""
    lstm = overall(reports, SEQUENCES, LSTM_LABEL)
    cnn = overall(reports, SEQUENCES, CNN_LAST_FRAME_LABEL)
    return bool(lstm["rmse_m"] < cnn["rmse_m"]), bool(lstm["r2"] > 0)

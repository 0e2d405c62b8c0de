"""Does bf16 training cost accuracy? Short YOLO fits at fp32 and bf16 on the same data and
seed, and a second bf16 seed to measure run-to-run noise.

    .venv/bin/python scripts/bench_precision_accuracy.py \
        [--data datasets/cnn-12-20-bg-rot-boom-medium] [--fraction 0.25] [--epochs 6] \
        [--out benchmarks.json]

Each fit is the training CLI with the reproduction's YOLO config (so the data, the recipe and
the validation split are those of `make reproduce`), ``--trainer.precision`` set explicitly and
``--seed_everything`` 0 or 1. The figure of merit is the best validation RMSE. bf16 costs no
accuracy when |bf16 − fp32| at seed 0 is no larger than |bf16 seed 0 − bf16 seed 1|. Samples
per second of each fit are recorded too (the whole fit, validation included).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.benchrecord import emit, record  # noqa: E402

CONFIG = "configs/train/yolo-cnn-12-20-bg-rot-boom-medium.yaml"
RUNS = (("fp32", "32-true", 0), ("bf16", "bf16-mixed", 0), ("bf16", "bf16-mixed", 1))


def best_val_rmse(run_dir: Path) -> float:
    best = next((run_dir / "checkpoints").glob("best_*.ckpt")).name
    return float(best.removesuffix(".ckpt").split("val_rmse")[1])


def fit(data: Path, precision: str, seed: int, fraction: float, epochs: int, work: Path):
    name = f"{precision}-seed{seed}"
    args = [sys.executable, "-m", "stereo_lightning", "fit", "--config", CONFIG]
    args += ["--data.init_args.root", str(data)]
    args += [
        "--data.init_args.dataset_name",
        json.loads((data / "dataset.json").read_text())["name"],
    ]
    args += ["--data.init_args.train_fraction", str(fraction)]
    args += ["--trainer.precision", precision, "--seed_everything", str(seed)]
    args += ["--trainer.max_epochs", str(epochs), "--trainer.enable_progress_bar", "false"]
    args += [
        "--trainer.logger.init_args.save_dir",
        str(work),
        "--trainer.logger.init_args.name",
        name,
    ]
    started = time.perf_counter()
    result = subprocess.run(args, cwd=REPO, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if result.returncode != 0:
        raise SystemExit(f"fit {name} failed:\n{result.stderr[-2000:]}")
    return best_val_rmse(next((work / name).glob("version_*"))), seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=REPO / "datasets/cnn-12-20-bg-rot-boom-medium")
    parser.add_argument("--fraction", type=float, default=0.25, help="of the train split")
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--out", type=Path, help="benchmarks.json to merge the records into")
    args = parser.parse_args(argv)
    if not (args.data / "dataset.json").exists():
        print(f"error: {args.data} holds no dataset (run `make reproduce` first)", file=sys.stderr)
        return 2
    command = "python scripts/bench_precision_accuracy.py " + " ".join(argv or sys.argv[1:])
    records, rmse = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, precision, seed in RUNS:
            value, seconds = fit(args.data, precision, seed, args.fraction, args.epochs, Path(tmp))
            rmse[(label, seed)] = value
            name = f"precision_check_val_rmse_{label}_seed{seed}_m"
            records.append(record(name, value, "m", command, precision))
            records.append(
                record(
                    f"precision_check_fit_{label}_seed{seed}_s", seconds, "s", command, precision
                )
            )
    precision_effect = abs(rmse[("bf16", 0)] - rmse[("fp32", 0)])
    seed_noise = abs(rmse[("bf16", 0)] - rmse[("bf16", 1)])
    records.append(
        record("precision_check_bf16_vs_fp32_val_rmse_m", precision_effect, "m", command)
    )
    records.append(record("precision_check_seed_noise_val_rmse_m", seed_noise, "m", command))
    emit(records, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

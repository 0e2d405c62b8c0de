"""Training throughput of the YOLO-inspired CNN at 320×180 on this machine's cores, and the
throughput of the data loader alone (it must be many times faster than training).

    .venv/bin/python scripts/bench_training.py [--frames 320] [--out benchmarks.json]

The data is a generated stand-in (stereo_lightning/testing/fake_dataset.py: the studio's
on-disk layout) of
`--frames` pairs at 320×180; the cache is built once, then timed reads are memmap slices.
Training runs through the real Lightning Trainer, task and DataModule; the first steps
(allocation, warm-up) are not timed. Prints JSON records, one a line, and merges them into
--out when given.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

import torch  # noqa: E402
from lightning.pytorch import Callback, Trainer  # noqa: E402

from stereo_lightning.data.datamodules import StereoPairDataModule  # noqa: E402
from stereo_lightning.machine.benchrecord import emit, record, skipped  # noqa: E402
from stereo_lightning.machine.hardware import emulation_reason  # noqa: E402
from stereo_lightning.tasks import PositionRegressionTask  # noqa: E402
from stereo_lightning.testing import write_fake_dataset  # noqa: E402

SIZE = (320, 180)


class StepTimer(Callback):
    """Wall and CPU time of training batches after `warmup` of them (loading included).

    On a shared machine wall time depends on the neighbours; samples per CPU-second of this
    process (times the threads used) is the better estimate of what the cores can do alone.
    """

    def __init__(self, warmup: int):
        self.warmup = warmup
        self.samples = 0
        self.start = self.end = self.cpu_start = self.cpu_end = 0.0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.warmup and not self.samples:
            self.start, self.cpu_start = time.perf_counter(), time.process_time()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step > self.warmup:
            self.samples += len(batch["target"])
            self.end, self.cpu_end = time.perf_counter(), time.process_time()

    @property
    def samples_per_s(self) -> float:
        return self.samples / (self.end - self.start)

    @property
    def samples_per_cpu_s(self) -> float:
        return self.samples / (self.cpu_end - self.cpu_start)


def loader_samples_per_s(datamodule: StereoPairDataModule, epochs: int) -> float:
    loader = datamodule.train_dataloader()
    next(iter(loader))  # workers started, file mapped
    samples, start = 0, time.perf_counter()
    for _ in range(epochs):
        for batch in loader:
            samples += len(datamodule.on_after_batch_transfer(batch, 0)["target"])
    return samples / (time.perf_counter() - start)


def train_samples_per_s(
    datamodule, channels_last: bool, threads: int, steps: int, warmup: int, precision="32-true"
) -> tuple[float, float]:
    """(samples per wall second, samples per CPU-second of this process)."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    task = PositionRegressionTask(arch="yolo", plot_residuals=False, channels_last=channels_last)
    timer = StepTimer(warmup)
    trainer = Trainer(
        max_steps=warmup + steps,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[timer],
        accelerator="cpu",
        precision=precision,
    )
    trainer.fit(task, datamodule)
    return timer.samples_per_s, timer.samples_per_cpu_s


def loader_records(root: Path, batch_size: int, command: str, records: list) -> dict:
    """The loader's samples a second at 0, 1 and 2 worker processes (records appended)."""
    rates = {}
    for workers in (0, 1, 2):
        candidate = StereoPairDataModule(
            str(root), size=SIZE, batch_size=batch_size, num_workers=workers
        )
        candidate.setup("fit")
        rates[workers] = loader_samples_per_s(candidate, epochs=5)
        name = f"loader_samples_per_s_320x180_bs{batch_size}_workers{workers}"
        records.append(record(name, rates[workers], "samples/s", command))
    return rates


def layout_records(datamodule, cores: int, args, command: str, records: list) -> dict:
    """Training samples a second at one thread and all cores, NCHW and channels-last."""
    rates = {}
    for threads in sorted({1, cores}):
        for channels_last in (False, True):
            rate, per_cpu_s = train_samples_per_s(
                datamodule, channels_last, threads, args.steps, args.warmup
            )
            rates[(threads, channels_last)] = rate
            layout = "channels_last" if channels_last else "nchw"
            name = f"train_samples_per_s_yolo_320x180_bs{args.batch_size}"
            name += f"_threads{threads}_{layout}"
            records.append(record(name, rate, "samples/s", command))
            cpu_name = name.replace("_per_s_", "_per_cpu_s_")
            records.append(record(cpu_name, per_cpu_s, "samples/CPU-s", command))
    return rates


def precision_records(datamodule, cores: int, args, command: str, records: list) -> None:
    """fp32 against bf16 autocast (the default where the CPU has AMX / AVX512-BF16), same
    data, all cores, channels-last: the ratio is what the default buys on this CPU; skipped
    with the reason where bf16 would be emulated."""
    by_precision = {}
    emulated = emulation_reason("bf16")
    for label, precision in (("fp32", "32-true"), ("bf16", "bf16-mixed")):
        name = f"train_yolo_samples_per_s_{label}"
        if label == "bf16" and emulated:
            records.append(skipped(name, "samples/s", emulated, command))
            continue
        rate, _ = train_samples_per_s(datamodule, True, cores, args.steps, args.warmup, precision)
        by_precision[label] = rate
        records.append(record(name, rate, "samples/s", command, precision))
    if emulated:
        records.append(skipped("train_yolo_bf16_over_fp32", "x", emulated, command))
    else:
        ratio = by_precision["bf16"] / by_precision["fp32"]
        records.append(
            record("train_yolo_bf16_over_fp32", ratio, "x", command, "bf16-mixed vs 32-true")
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=320, help="generated training pairs")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--steps", type=int, default=12, help="timed training steps per variant")
    parser.add_argument("--warmup", type=int, default=2, help="untimed steps first")
    parser.add_argument("--workdir", type=Path, help="where the dataset goes (default: a temp dir)")
    parser.add_argument("--out", type=Path, help="merge the records into this benchmarks.json")
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    command = "python scripts/bench_training.py " + " ".join(argv or sys.argv[1:])
    records = []

    with tempfile.TemporaryDirectory() as tmp:
        root = write_fake_dataset(
            (args.workdir or Path(tmp)) / "bench-pairs",
            name="bench-pairs",
            splits={"train": args.frames, "val": 8},
            size=SIZE,
        )
        datamodule = StereoPairDataModule(str(root), size=SIZE, batch_size=args.batch_size)
        start = time.perf_counter()
        datamodule.setup("fit")
        build_s = time.perf_counter() - start
        records.append(
            record("cache_build_frames_per_s_320x180", args.frames / build_s, "frames/s", command)
        )

        loader_rates = loader_records(root, args.batch_size, command, records)
        train_rates = layout_records(datamodule, cores, args, command, records)
        precision_records(datamodule, cores, args, command, records)

    best_train = max(train_rates.values())
    best_loader = max(loader_rates.values())
    records.append(
        record(
            f"train_samples_per_s_yolo_320x180_bs{args.batch_size}",
            best_train,
            "samples/s",
            command,
        )
    )
    records.append(
        record("loader_over_training_throughput", best_loader / best_train, "x", command)
    )
    load = os.getloadavg()[0]
    records.append(record("bench_training_load_average_1min", load, f"on {cores} cores", command))
    emit(records, args.out)


if __name__ == "__main__":
    main()

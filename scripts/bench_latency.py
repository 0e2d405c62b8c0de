"""Batch-1 CPU latency of the thesis's CNNs and of the streaming CNN-LSTM per new frame.

    .venv/bin/python scripts/bench_latency.py [--out benchmarks.json] [--threads 2]
        [--iterations 50] [--cnns small,medium,large,yolo,yolo_strided] [--skip-stream]

Prints one JSON record per figure ({name, value, unit, command, date, machine}) and merges
them into --out. Weights are random (latency does not depend on their values). Each figure is
the median (and the 95th percentile) over --iterations timed calls after warm-up; the machine
is shared, so compare figures from one run; ``_min_ms`` is the least disturbed call and the
run records the load average it ran under. Records:

- ``cnn_<name>_batch1_{median,p95}_ms``: the tuned path the live predictors use (inference
  form with up-sampling folded into the next conv, channels-last, ``inference_mode``);
  YOLO also gets ``..._untuned_...`` (plain eager) and ``..._channels_last_...`` (no folding)
  and ``..._onnxruntime_...`` (the folded graph in onnxruntime), to show where the time goes.
- ``cnn_lstm_yolo_stream_push_{median,p95}_ms``: new frame → answer (CNN pass + element-wise
  LSTM step), with ``prepare()`` done in the idle time between frames;
  ``..._prepare_...``: that idle-time work (the recurrent products);
  ``..._frame_total_...``: both back to back, i.e. the cost when frames arrive with no idle
  time; each for ``fp32`` (exact) and ``bf16`` (reduced-precision products);
  ``cnn_lstm_yolo_stream_window_fp32_...``: the plain ring-of-4 predictor (head re-run).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from stereo_lightning.benchrecord import emit, record
from stereo_lightning.inference.export import export_onnx
from stereo_lightning.inference.fast_cnn import inference_cnn
from stereo_lightning.inference.runtime import OnnxCNNRunner, TorchCNNRunner
from stereo_lightning.inference.streaming import StreamingCNNLSTM
from stereo_lightning.models import CNNLSTM, build_cnn

THESIS_CNNS = ("small", "medium", "large", "yolo", "yolo_strided")


def timings(call: Callable[[], object], iterations: int, warmup: int = 3) -> list[float]:
    for _ in range(warmup):
        call()
    elapsed = []
    for _ in range(iterations):
        start = time.perf_counter()
        call()
        elapsed.append((time.perf_counter() - start) * 1e3)
    return elapsed


def runner_timings(runner: Callable[[torch.Tensor], object], image, count: int) -> list[float]:
    return timings(lambda: runner(image), count)


def percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


def summary(name: str, elapsed: list[float]) -> list[dict]:
    return [
        record(f"{name}_median_ms", statistics.median(elapsed), "ms"),
        record(f"{name}_p95_ms", percentile(elapsed, 0.95), "ms"),
        record(f"{name}_min_ms", min(elapsed), "ms"),  # the least disturbed call
    ]


def random_image(cnn) -> torch.Tensor:
    return torch.rand(cnn.input_size, generator=torch.Generator().manual_seed(0))


def bench_cnns(names: list[str], iterations: int, threads: int) -> list[dict]:
    records = []
    for name in names:
        cnn = build_cnn(name).eval()
        image = random_image(cnn)
        # Small and Large take seconds a call on two cores: fewer iterations there.
        count = iterations if name in ("yolo", "yolo_strided") else max(5, iterations // 10)
        runner = TorchCNNRunner(cnn)  # its own inference copy of the weights
        if name != "yolo":
            del cnn  # Small is 1.8 GB a copy
        records += summary(f"cnn_{name}_batch1", runner_timings(runner, image, count))
        if name == "yolo":
            untuned = TorchCNNRunner(cnn, channels_last=False, fold_upsampling=False)
            records += summary("cnn_yolo_batch1_untuned", runner_timings(untuned, image, count))
            unfolded = TorchCNNRunner(cnn, fold_upsampling=False)
            records += summary(
                "cnn_yolo_batch1_channels_last", runner_timings(unfolded, image, count)
            )
            with tempfile.TemporaryDirectory() as folder:
                path = export_onnx(inference_cnn(cnn), Path(folder) / "yolo.onnx")
                onnx_runner = OnnxCNNRunner(path, cnn.input_size, threads=threads)
                records += summary(
                    "cnn_yolo_batch1_onnxruntime", runner_timings(onnx_runner, image, count)
                )
        del runner
    return records


def random_cnn_lstm(cnn_name: str) -> CNNLSTM:
    """A full-size CNN-LSTM with random weights, without the ~20 s orthogonal init."""
    with torch.device("meta"):
        model = CNNLSTM(build_cnn(cnn_name))
    model = model.to_empty(device="cpu")
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.uniform_(-0.02, 0.02, generator=generator)
    return model.eval()


def bench_stream(iterations: int) -> list[dict]:
    model = random_cnn_lstm("yolo")
    image = random_image(model.cnn)
    cnn_runner = TorchCNNRunner(model.cnn)
    records = []
    for precision in ("fp32", "bf16"):
        stream = StreamingCNNLSTM(model, precision=precision, cnn_runner=cnn_runner)
        for _ in range(4):  # fill the window
            stream.push(image)
        push, prepare, total = [], [], []
        for _ in range(iterations):
            start = time.perf_counter()
            stream.push(image)
            middle = time.perf_counter()
            stream.prepare()
            end = time.perf_counter()
            push.append((middle - start) * 1e3)
            prepare.append((end - middle) * 1e3)
            total.append((end - start) * 1e3)
        prefix = f"cnn_lstm_yolo_stream_{precision}"
        records += summary(f"{prefix}_push", push)
        records += summary(f"{prefix}_prepare", prepare)
        records += summary(f"{prefix}_frame_total", total)
    window = StreamingCNNLSTM(model, mode="window", cnn_runner=cnn_runner)
    records += summary(
        "cnn_lstm_yolo_stream_window_fp32_frame_total",
        timings(lambda: window.push(image), max(5, iterations // 2), warmup=4),
    )
    return records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="benchmarks.json to merge the records into")
    parser.add_argument("--threads", type=int, default=2, help="intra-op threads (2 cores)")
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--cnns", default=",".join(THESIS_CNNS))
    parser.add_argument("--skip-stream", action="store_true")
    args = parser.parse_args(argv)
    names = [n for n in args.cnns.split(",") if n]
    unknown = sorted(set(names) - set(THESIS_CNNS))
    if unknown or args.iterations < 1 or args.threads < 1:
        print(f"error: unknown CNN(s) {unknown} or non-positive count", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    records = bench_cnns(names, args.iterations, args.threads)
    if not args.skip_stream:
        records += bench_stream(args.iterations)
    records.append(record("bench_latency_torch_threads", args.threads, "threads"))
    # Other work on the same cores inflates medians and p95s: record how busy they were.
    records.append(record("bench_latency_load_average_1min", os.getloadavg()[0], "runnable"))
    emit(records, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Batch-1 CPU latency of the thesis's CNNs and of the streaming CNN-LSTM per new frame.

    .venv/bin/python scripts/bench_latency.py [--out benchmarks.json] [--threads 1,2]
        [--iterations 50] [--cnns small,medium,large,yolo,yolo_strided] [--skip-stream]

Also records the machine's ceilings (``machine_sgemm_t<n>_gflops``,
``machine_matvec_t<n>_gbytes_per_s``) and the work per frame they bound
(``cnn_yolo_folded_gflop_per_frame``, ``cnn_lstm_head_recurrent_mbytes_per_frame``).

Prints one JSON record per figure ({name, value, unit, command, date, machine}) and merges
them into --out. Weights are random (latency does not depend on their values). Each figure is
the median (and the 95th percentile) over --iterations timed calls after warm-up; the machine
is shared, so compare figures from one run; ``_min_ms`` is the least disturbed call and the
run records the load average it ran under. Every name ends in ``_t<threads>``; single-thread
figures also get ``_cpu_median_ms``, the calling thread's CPU time per call, which leaves out
the time other processes held the cores. ``OMP_WAIT_POLICY`` defaults to ``PASSIVE`` here
(see below); set it in the environment to compare. Records:

- ``cnn_<name>_batch1_t<n>_{median,p95,min}_ms``: the tuned path the live predictors use
  (inference form with up-sampling folded into the next conv, channels-last,
  ``inference_mode``); YOLO also gets ``_untuned`` (plain eager, contiguous),
  ``_channels_last`` (no folding) and ``_onnxruntime`` (the folded graph in onnxruntime).
- ``cnn_lstm_yolo_stream_<setup>_push_…``: new frame → answer (one CNN pass + the element-wise
  LSTM step), with ``prepare()`` done in the idle time between frames; ``_prepare_…``: that
  idle-time work (the recurrent products); ``_frame_total_…``: both back to back, the cost
  when frames arrive with no idle time. Setups: ``fp32`` (exact; recurrent products in
  onnxruntime), ``fp32_onnxruntime_cnn`` (the same, CNN in onnxruntime too),
  ``fp32_torch_products`` (exact, products as blocked torch mat-vecs), ``int8`` and
  ``int8_onnxruntime_cnn`` (8-bit recurrent weights), ``bf16`` (bfloat16 products in torch),
  ``fp32_overlap_frame_total`` and ``int8_bf16_cnn_overlap_frame_total`` (frames back to
  back, each frame's products on a worker thread beside the next CNN pass) and
  ``window_fp32`` (the plain ring-of-4 predictor that re-runs the head every frame), and
  ``int8_bf16_cnn_pose`` and ``fp32_pose`` (the two defaults with attitude and σ outputs;
  headline ``latency_cnn_lstm_stream_pose_cost_ratio`` is the frame time of this CPU's
  default with them over the plain default's). Where bf16 is emulated (no AMX, no
  AVX512-BF16) every bf16 figure is recorded as skipped, with the reason, never timed.
"""

from __future__ import annotations

import argparse
import functools
import os
import re
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

# Before torch loads OpenMP: spinning worker threads wait for a sibling that another process
# has pre-empted, and on these 2 shared cores made 2-thread calls ~10× slower than 1-thread
# ones (352 vs 33 ms for YOLO); passive waiting brings 2 threads back to 32 ms.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import torch

from stereo_lightning.inference.export import export_onnx
from stereo_lightning.inference.fast_cnn import inference_cnn
from stereo_lightning.inference.pair import OnnxKeypointRunner
from stereo_lightning.inference.runtime import OnnxCNNRunner, TorchCNNRunner
from stereo_lightning.inference.streaming import StreamingCNNLSTM
from stereo_lightning.machine.benchrecord import emit, record, skipped
from stereo_lightning.machine.hardware import default_precision, emulation_reason
from stereo_lightning.models import CNNLSTM, build_cnn
from stereo_lightning.models.pose import PoseCNN

THESIS_CNNS = ("small", "medium", "large", "yolo", "yolo_strided")
# None where bf16 is native; else why every bf16 figure is recorded as skipped, not timed.
BF16_EMULATED = emulation_reason("bf16")


@dataclass
class Timings:
    """Per-call wall time and CPU time of the calling thread, in ms. With one intra-op thread
    all the work runs in the calling thread, so its CPU time is the call's cost without the
    waits that other processes on the shared cores add to the wall time."""

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    def timed(self, call: Callable[[], object]) -> None:
        wall, cpu = time.perf_counter(), time.thread_time()
        call()
        self.cpu.append((time.thread_time() - cpu) * 1e3)
        self.wall.append((time.perf_counter() - wall) * 1e3)


def timings(call: Callable[[], object], iterations: int, warmup: int = 3) -> Timings:
    for _ in range(warmup):
        call()
    result = Timings()
    for _ in range(iterations):
        result.timed(call)
    return result


def runner_timings(runner: Callable[[torch.Tensor], object], image, count: int) -> Timings:
    return timings(lambda: runner(image), count)


def percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


def summary(name: str, measured: Timings | list[float]) -> list[dict]:
    wall = measured.wall if isinstance(measured, Timings) else measured
    records = [
        record(f"{name}_median_ms", statistics.median(wall), "ms"),
        record(f"{name}_p95_ms", percentile(wall, 0.95), "ms"),
        record(f"{name}_min_ms", min(wall), "ms"),  # the least disturbed call
    ]
    if isinstance(measured, Timings) and name.endswith("_t1"):
        records.append(record(f"{name}_cpu_median_ms", statistics.median(measured.cpu), "ms"))
    return records


def random_image(cnn) -> torch.Tensor:
    return torch.rand(cnn.input_size, generator=torch.Generator().manual_seed(0))


def bench_cnns(names: list[str], iterations: int, thread_counts: list[int]) -> list[dict]:
    records = []
    for name in names:
        cnn = build_cnn(name).eval()
        image = random_image(cnn)
        # Small and Large take seconds a call on two cores: fewer iterations there.
        count = iterations if name in ("yolo", "yolo_strided") else max(5, iterations // 10)
        # each runner holds its own inference copy
        runners = {"": TorchCNNRunner(cnn, precision="fp32")}
        if name == "yolo":
            if BF16_EMULATED is None:
                runners["_bf16"] = TorchCNNRunner(cnn, precision="bf16")
            runners["_untuned"] = TorchCNNRunner(
                cnn, channels_last=False, fold_upsampling=False, precision="fp32"
            )
            runners["_channels_last"] = TorchCNNRunner(cnn, fold_upsampling=False, precision="fp32")
            folder = tempfile.TemporaryDirectory()
            onnx_path = export_onnx(inference_cnn(cnn), Path(folder.name) / "yolo.onnx")
        del cnn  # Small is 1.8 GB a copy
        for threads in thread_counts:
            torch.set_num_threads(threads)
            if name == "yolo":
                runners["_onnxruntime"] = OnnxCNNRunner(onnx_path, image.shape, threads=threads)
            for variant, runner in runners.items():
                elapsed = runner_timings(runner, image, count)
                records += summary(f"cnn_{name}_batch1{variant}_t{threads}", elapsed)
        if name == "yolo":
            folder.cleanup()
            if BF16_EMULATED is not None:
                records.append(skipped(f"cnn_{name}_batch1_bf16_median_ms", "ms", BF16_EMULATED))
    return records


def exact_heat_maps(rig, body: np.ndarray, stride: int, grid: tuple[int, int]):
    """Logits and offsets a perfect network would give for one pose: every landmark found,
    so the timed geometry runs the whole triangulation and fit, not an early fallback."""
    from stereo_lightning.keypoints.geometry import project_landmarks
    from stereo_lightning.keypoints.heatmaps import heatmap_targets

    labels = project_landmarks(rig, np.array([16.0, 0.3, -0.8]), np.array([3.0, -2.0, 4.0]), body)
    pixels = torch.as_tensor(labels.pixels, dtype=torch.float64)  # (2, K, 2): left, right
    visible = torch.as_tensor(labels.inside)
    heat, offsets, _, _ = heatmap_targets(pixels, visible, grid, stride)
    logits = torch.logit(heat.float().clamp(1e-4, 1 - 1e-4))
    offset_maps = offsets.float()[..., None, None].expand(*offsets.shape, *grid)
    return logits, offset_maps.reshape(2, -1, *grid)


# The key-point network's inputs timed: the shipped 320 × 180, and the 640 × 360 the 12–50 m
# network sees (docs/keypoints.md, "The network at 640 × 360"), whose records say the size.
KEYPOINT_INPUTS = ((320, 180), (640, 360))


def bench_keypoint_pair(iterations: int, thread_counts: list[int]) -> list[dict]:
    """One pair through the stereo key-point estimator at fp32 (docs/keypoints.md) at each of
    KEYPOINT_INPUTS: the network on both images (random weights: the cost does not depend on
    them) and the geometry (decode, triangulate, fit) on exact heat maps of every landmark."""
    records = []
    for width, height in KEYPOINT_INPUTS:
        tag = "" if (width, height) == KEYPOINT_INPUTS[0] else f"_{width}x{height}"
        records += _keypoint_pair_at(width, height, tag, iterations, thread_counts)
    return records


def _keypoint_pair_at(width: int, height: int, tag: str, iterations: int,
                      thread_counts: list[int]) -> list[dict]:  # fmt: skip
    from stereo_lightning.keypoints.estimator import KeypointGeometry
    from stereo_lightning.keypoints.landmarks import template
    from stereo_lightning.models.keypoint import STRIDE, KeypointNet
    from stereo_lightning.studio.camera import StereoRig

    rig = StereoRig(hfov_deg=70.0, width=width, height=height, baseline_m=2.0)
    body = np.asarray(template("a10")[1], dtype=float)
    network = KeypointNet(len(body), (3, rig.height, rig.width)).eval()
    geometry = KeypointGeometry(rig, "a10", (rig.width, rig.height), STRIDE)
    images = torch.rand((2, 3, rig.height, rig.width), generator=torch.Generator().manual_seed(0))
    heat, offsets = exact_heat_maps(rig, body, STRIDE, (rig.height // STRIDE, rig.width // STRIDE))
    assert geometry.poses(heat, offsets)["used"][0] == len(body)  # the whole fit is timed
    folder = tempfile.TemporaryDirectory()
    onnx_path = export_onnx(network, Path(folder.name) / "keypoints.onnx")
    records = []
    for threads in thread_counts:
        torch.set_num_threads(threads)

        def network_only():
            with torch.no_grad():
                network(images)

        onnx = OnnxKeypointRunner(onnx_path, threads)
        onnx_only = functools.partial(onnx, images.numpy())
        for runtime, run in (("", network_only), ("_onnxruntime", onnx_only)):
            net = timings(run, iterations)
            fit = timings(lambda: geometry.poses(heat, offsets), iterations)
            total = Timings(
                [n + f for n, f in zip(net.wall, fit.wall, strict=True)],
                [n + f for n, f in zip(net.cpu, fit.cpu, strict=True)],
            )
            records += summary(f"keypoint_pair{tag}{runtime}_network_t{threads}", net)
            records += summary(f"keypoint_pair{tag}{runtime}_geometry_t{threads}", fit)
            records += summary(f"keypoint_pair{tag}{runtime}_total_t{threads}", total)
    folder.cleanup()
    return records


def bench_machine(thread_counts: list[int]) -> list[dict]:
    """The two ceilings the latency targets meet: dense fp32 GEMM throughput (a 2048³ matrix
    product, about the best any convolution can do) and memory bandwidth (one fp32
    8192×2048 matrix-vector product, the LSTM head's operation), beside the work per frame
    (the folded YOLO CNN's FLOPs, the head's recurrent weights)."""
    from torch.utils.flop_counter import FlopCounterMode

    records = []
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    weight, vector = torch.randn(8192, 2048), torch.randn(2048)
    a16, b16 = (a.bfloat16(), b.bfloat16()) if BF16_EMULATED is None else (None, None)
    for threads in thread_counts:
        torch.set_num_threads(threads)
        gemm = timings(lambda: a @ b, 10)
        flops = 2 * 2048**3 / (statistics.median(gemm.wall) / 1e3)
        records.append(record(f"machine_sgemm_t{threads}_gflops", flops / 1e9, "GFLOP/s"))
        bf16_name = f"machine_bf16_gemm_t{threads}_gflops"
        if BF16_EMULATED is None:
            gemm16 = timings(lambda: a16 @ b16, 10)
            flops16 = 2 * 2048**3 / (statistics.median(gemm16.wall) / 1e3)
            records.append(record(bf16_name, flops16 / 1e9, "GFLOP/s"))
        else:
            records.append(skipped(bf16_name, "GFLOP/s", BF16_EMULATED))
        matvec = timings(lambda: torch.mv(weight, vector), 30)
        bandwidth = weight.numel() * 4 / (statistics.median(matvec.wall) / 1e3)
        records.append(record(f"machine_matvec_t{threads}_gbytes_per_s", bandwidth / 1e9, "GB/s"))
    cnn = inference_cnn(build_cnn("yolo"))
    with FlopCounterMode(display=False) as counter, torch.inference_mode():
        cnn(random_image(cnn)[None])
    records.append(
        record("cnn_yolo_folded_gflop_per_frame", counter.get_total_flops() / 1e9, "GFLOP")
    )
    head_bytes = 3 * 4 * 2048 * 2048 * 4  # three 8192×2048 fp32 W_hh, read once per frame
    records.append(record("cnn_lstm_head_recurrent_mbytes_per_frame", head_bytes / 1e6, "MB"))
    return records


def random_cnn_lstm(cnn_name: str, pose: bool = False) -> CNNLSTM:
    """A full-size CNN-LSTM with random weights, without the ~20 s orthogonal init; ``pose``
    gives it the attitude head (on its CNN) and σ (on its LSTM states)."""
    with torch.device("meta"):
        cnn = build_cnn(cnn_name)
        if pose:
            cnn = PoseCNN(cnn, attitude=True, uncertainty=True, allocentric=True)
        model = CNNLSTM(cnn, uncertainty=pose)
    model = model.to_empty(device="cpu")
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.uniform_(-0.02, 0.02, generator=generator)
    return model.eval()


def stream_timings(stream: StreamingCNNLSTM, image, iterations: int) -> dict[str, Timings]:
    for _ in range(4):  # fill the window
        stream.push(image)
        stream.prepare()
    parts = {"push": Timings(), "prepare": Timings(), "frame_total": Timings()}
    for _ in range(iterations):
        before = len(parts["push"].wall)
        parts["push"].timed(lambda: stream.push(image))
        parts["prepare"].timed(stream.prepare)
        for clock in ("wall", "cpu"):
            push, prepare = getattr(parts["push"], clock), getattr(parts["prepare"], clock)
            getattr(parts["frame_total"], clock).append(push[before] + prepare[before])
    return parts


def bench_stream(iterations: int, thread_counts: list[int]) -> list[dict]:
    model = random_cnn_lstm("yolo")
    pose_model = random_cnn_lstm("yolo", pose=True)
    image = random_image(model.cnn)
    torch_cnn = TorchCNNRunner(model.cnn, precision="fp32")
    folder = tempfile.TemporaryDirectory()
    onnx_path = export_onnx(inference_cnn(model.cnn), Path(folder.name) / "yolo.onnx")
    records = []
    for threads in thread_counts:
        torch.set_num_threads(threads)
        onnx_cnn = OnnxCNNRunner(onnx_path, image.shape, threads=threads)
        setups = {
            "fp32": StreamingCNNLSTM(model, precision="fp32", cnn_runner=torch_cnn),
            "fp32_onnxruntime_cnn": StreamingCNNLSTM(model, precision="fp32", cnn_runner=onnx_cnn),
            "fp32_torch_products": StreamingCNNLSTM(
                model, precision="fp32", products="torch", cnn_runner=torch_cnn
            ),
            "int8": StreamingCNNLSTM(model, precision="int8", cnn_runner=torch_cnn),
            "int8_onnxruntime_cnn": StreamingCNNLSTM(model, precision="int8", cnn_runner=onnx_cnn),
            # The fp32 default with the pose outputs (attitude and σ): what they cost.
            "fp32_pose": StreamingCNNLSTM(pose_model, precision="fp32"),
        }
        if BF16_EMULATED is None:
            setups |= {
                "bf16": StreamingCNNLSTM(
                    model, precision="bf16", products="torch", cnn_runner=torch_cnn
                ),
                # bf16 everywhere: the recurrent products and the CNN's weights
                "bf16_bf16_cnn": StreamingCNNLSTM(model, precision="bf16", cnn_precision="bf16"),
                "int8_bf16_cnn": StreamingCNNLSTM(model, precision="int8", cnn_precision="bf16"),
                # The bf16 default with the pose outputs.
                "int8_bf16_cnn_pose": StreamingCNNLSTM(
                    pose_model, precision="int8", cnn_precision="bf16"
                ),
            }
        else:
            for label in ("bf16", "bf16_bf16_cnn", "int8_bf16_cnn", "int8_bf16_cnn_pose"):
                name = f"cnn_lstm_yolo_stream_{label}_frame_total_t{threads}_median_ms"
                records.append(skipped(name, "ms", BF16_EMULATED))
        for label, stream in setups.items():
            for part, elapsed in stream_timings(stream, image, iterations).items():
                records += summary(f"cnn_lstm_yolo_stream_{label}_{part}_t{threads}", elapsed)
        # Frames back to back, the products of each overlapping the next CNN pass.
        overlapped_setups = {"fp32": {"precision": "fp32", "cnn_runner": torch_cnn}}
        if BF16_EMULATED is None:
            overlapped_setups["int8_bf16_cnn"] = {"precision": "int8", "cnn_precision": "bf16"}
        for label, options in overlapped_setups.items():
            with StreamingCNNLSTM(model, overlap=True, **options) as overlapped:
                elapsed = timings(lambda s=overlapped: s.push(image), iterations, warmup=4)
            # Wall time only: the calling thread's CPU time leaves out the worker's share.
            records += summary(
                f"cnn_lstm_yolo_stream_{label}_overlap_frame_total_t{threads}", elapsed.wall
            )
        window = StreamingCNNLSTM(model, precision="fp32", mode="window", cnn_runner=torch_cnn)
        elapsed = timings(lambda w=window: w.push(image), max(5, iterations // 2), warmup=4)
        records += summary(f"cnn_lstm_yolo_stream_window_fp32_frame_total_t{threads}", elapsed)
    folder.cleanup()
    return records


def headline_records(records: list[dict], names: list[str], skip_stream: bool) -> list[dict]:
    """The issue's two latency figures at this CPU's default precision (bf16 where native),
    the best thread count: YOLO at batch 1 and the streaming CNN-LSTM per new frame."""
    precision = default_precision()
    by_name = {r["name"]: r["value"] for r in records if r["value"] is not None}

    def best(pattern: str) -> float | None:
        values = [v for n, v in by_name.items() if re.fullmatch(pattern, n)]
        return min(values) if values else None

    headline = []
    yolo_variant = "_bf16" if precision == "bf16" else ""
    yolo = best(rf"cnn_yolo_batch1{yolo_variant}_t\d+_median_ms")
    if "yolo" in names and yolo is not None:
        headline.append(record("latency_yolo_bs1_ms", yolo, "ms", precision=precision))
    stream_variant = "int8_bf16_cnn" if precision == "bf16" else "fp32"  # the streaming default
    stream = best(rf"cnn_lstm_yolo_stream_{stream_variant}_frame_total_t\d+_median_ms")
    if not skip_stream and stream is not None:
        stream_precision = "int8 products, bf16 CNN" if precision == "bf16" else "fp32"
        headline.append(
            record("latency_cnn_lstm_stream_frame_ms", stream, "ms", precision=stream_precision)
        )
        pose = best(rf"cnn_lstm_yolo_stream_{stream_variant}_pose_frame_total_t\d+_median_ms")
        if pose is not None and stream:
            headline.append(record("latency_cnn_lstm_stream_pose_frame_ms", pose, "ms",
                                   precision=stream_precision))  # fmt: skip
            headline.append(record("latency_cnn_lstm_stream_pose_cost_ratio", pose / stream, "1",
                                   precision=stream_precision))  # fmt: skip
    # The deployed path is whichever runtime is faster on this CPU.
    keypoint = best(r"keypoint_pair(_onnxruntime)?_total_t\d+_median_ms")
    if keypoint is not None:
        headline.append(record("latency_keypoint_pair_ms", keypoint, "ms", precision="fp32"))
    return headline


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="benchmarks.json to merge the records into")
    parser.add_argument("--threads", default="1,2", help="intra-op thread counts to try")
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--cnns", default=",".join(THESIS_CNNS))
    parser.add_argument("--skip-stream", action="store_true")
    args = parser.parse_args(argv)
    names = [n for n in args.cnns.split(",") if n]
    unknown = sorted(set(names) - set(THESIS_CNNS))
    try:
        thread_counts = [int(n) for n in args.threads.split(",")]
    except ValueError:
        thread_counts = []
    if unknown or args.iterations < 1 or not thread_counts or min(thread_counts) < 1:
        print(
            f"error: bad arguments (unknown CNNs {unknown}, threads {args.threads!r}, "
            f"iterations {args.iterations})",
            file=sys.stderr,
        )
        return 2
    records = bench_machine(thread_counts)
    records += bench_cnns(names, args.iterations, thread_counts)
    if not args.skip_stream:
        records += bench_stream(args.iterations, thread_counts)
    records += bench_keypoint_pair(args.iterations, thread_counts)
    records += headline_records(records, names, args.skip_stream)
    # Other work on the same cores inflates medians and p95s: record how busy they were.
    records.append(record("bench_latency_load_average_1min", os.getloadavg()[0], "runnable"))
    passive = os.environ.get("OMP_WAIT_POLICY", "").upper() == "PASSIVE"
    records.append(record("bench_latency_omp_wait_passive", float(passive), "bool"))
    emit(records, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

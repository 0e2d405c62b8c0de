"""A trained CNN-LSTM run through the streaming predictor over a dataset's sequences, into a
prediction file that ``make evaluate`` scores with the batch model's.

    python -m stereo_lightning.inference.stream_predict CHECKPOINT --data DATASET
        --out PREDICTIONS.parquet [--split test] [--precision fp32|int8|bf16]
        [--products onnxruntime|torch] [--overwrite]

Each sequence's frames are pushed one by one into a fresh stream, so the answer after the
last frame is the prediction for the sequence, exactly what the batch model gives at fp32 and
what the reduced-precision paths change: running this once per precision is how their effect
on RMSE is measured. ``latency_ms`` is the wall time of the last frame's ``push`` with no
idle time before it (its recurrent products included): the per-frame cost of frames arriving
back to back.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from stereo_lightning.console import program
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.inference.recurrent_products import BACKENDS
from stereo_lightning.inference.streaming import StreamingCNNLSTM
from stereo_lightning.models.cnn_lstm import CNNLSTM
from stereo_lightning.models.errors import ArchitectureMismatch, ModelError
from stereo_lightning.output_guard import refuse_destructive_output


def stream_predictions(
    stream: StreamingCNNLSTM, images: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(N, T, H, W, C) uint8 difference images → (N, 3) positions, (N,) last-frame ms and,
    for a network with pose heads, ``attitude_deg`` and ``sigma_m`` (N, 3) each."""
    positions, latencies, extras = [], [], {}
    for sequence in images:
        stream.reset()
        # A copy off the read-only memmap, then the DataModules' images_to_float.
        frames = torch.from_numpy(np.array(sequence)).permute(0, 3, 1, 2).float().div_(255.0)
        for frame in frames[:-1]:
            stream.push(frame)
        started = time.perf_counter()
        answer = stream.push(frames[-1])
        latencies.append((time.perf_counter() - started) * 1e3)
        if isinstance(answer, dict):
            for key, value in answer.items():
                if key != "position":
                    extras.setdefault(key, []).append(value)
            answer = answer["position"]
        positions.append(answer)
    return np.stack(positions), np.asarray(latencies), {k: np.stack(v) for k, v in extras.items()}


def extra_columns(extras: dict[str, np.ndarray], true_attitudes: np.ndarray) -> dict:
    """The pose outputs as the prediction file's columns (docs/reference/data-format.md)."""
    columns = {}
    if "attitude_deg" in extras:
        for k, angle in enumerate(("roll", "pitch", "yaw")):
            columns[f"{angle}_pred"] = extras["attitude_deg"][:, k]
            columns[f"{angle}_true"] = true_attitudes[:, k]
    if "sigma_m" in extras:
        for k, axis in enumerate("xyz"):
            columns[f"sigma_{axis}_m"] = extras["sigma_m"][:, k]
    return columns


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    from stereo_lightning.data.cache import load_split_arrays
    from stereo_lightning.models.registry import load_model

    parser = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.inference.stream_predict"),
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("checkpoint", help="CNN-LSTM Lightning checkpoint or state-dict file")
    parser.add_argument("--data", type=Path, required=True, help="a rendered sequence dataset")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument(
        "--precision",
        choices=("fp32", "int8", "bf16"),
        help="default: int8 products with a bf16 CNN where bf16 is native, else fp32 (exact)",
    )
    parser.add_argument(
        "--products", choices=BACKENDS, help="default: torch for bf16, else onnxruntime"
    )
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    refuse_destructive_output(args.out, [args.checkpoint, args.data])
    if args.out.exists() and not args.overwrite:
        raise ModelError(f"{args.out} exists; pass --overwrite to replace it")
    model = load_model(args.checkpoint)
    if not isinstance(model, CNNLSTM):
        raise ArchitectureMismatch(
            f"{args.checkpoint} holds a {model.architecture}, not a CNN-LSTM"
        )
    channels, height, width = model.cnn.input_size
    arrays = load_split_arrays(
        args.data,
        args.split,
        size=(width, height),
        grayscale=channels == 1,
        frames=model.sequence_length,
    )
    stream = StreamingCNNLSTM(model, precision=args.precision, products=args.products)
    predicted, latency, extras = stream_predictions(stream, arrays.images)
    table = predictions_table(
        arrays.sample_ids,
        predicted,
        arrays.labels,
        split=args.split,
        latency_ms=latency,
        metadata={"architecture": model.architecture, "precision": stream.precision},
        extra=extra_columns(extras, arrays.attitudes),
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    partial = args.out.with_name(args.out.name + ".partial")
    pq.write_table(table, partial)
    partial.replace(args.out)
    print(
        f"{args.out}: {len(predicted)} sequences, {stream.precision} products in "
        f"{stream.products}, last-frame latency median {np.median(latency):.1f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

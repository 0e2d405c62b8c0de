"""The streaming CNN-LSTM's one heavy operation: W_hh·h for each axis and each open window.

``products(hidden)`` maps (axes, n, H) hidden states to (axes, n, 4H) recurrent
pre-activations. Each axis's W_hh is a 4H × H = 8192 × 2048 matrix (64 MiB in fp32), far
beyond the caches, and n is only the T − 1 = 3 windows still open: the product is bound by
memory bandwidth, so what matters is reading each matrix from memory once per frame for all
n vectors, and in as few bytes as the precision allows.

- ``TorchRecurrentProducts``: matrix-vector products over cache-sized row blocks of W_hh
  (one block from memory serves all n vectors); fp32 (exact) or bf16 (half the bytes; on this
  AVX2-only CPU the bf16 kernels are slower than fp32, see streaming.py).
- ``OnnxRecurrentProducts``: one MatMul per axis in onnxruntime, whose MLAS GEMM streams the
  pre-packed transposed matrix once for a short batch of rows — measured here 13.9 ms for the
  three axes against the blocked torch path's 23.5 ms, both exact fp32. ``int8`` quantizes the
  weights (dynamic quantization, 8-bit weights with one scale per matrix, activations
  quantized per call): 8.0 ms, with products ~2 % off in the worst element, so the outputs are
  no longer the batch model's.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np
import torch

TORCH_PRECISIONS = {"fp32": torch.float32, "bf16": torch.bfloat16}
ONNX_PRECISIONS = ("fp32", "int8")
BACKENDS = ("onnxruntime", "torch")


class TorchRecurrentProducts:
    def __init__(self, recurrent: torch.Tensor, precision: str = "fp32", block_rows: int = 512):
        """``recurrent``: (axes, 4H, H) W_hh matrices."""
        if block_rows < 1:
            raise ValueError(f"block_rows must be positive, got {block_rows}")
        self.weights = recurrent.detach().to(TORCH_PRECISIONS[precision]).contiguous()
        self.block_rows = block_rows

    def __call__(self, hidden: torch.Tensor) -> torch.Tensor:
        hidden = hidden.to(self.weights.dtype)
        if self.weights.dtype == torch.bfloat16:
            # bf16 matrix-vector products take a slow path; one batched h·Wᵀ GEMM per axis
            # reads each matrix once at oneDNN's speed (13.5 against 25.5 ms on one AMX core).
            return torch.bmm(hidden, self.weights.transpose(1, 2)).to(torch.float32)
        axes, count, _ = hidden.shape
        rows = self.weights.shape[1]
        out = torch.empty(axes, count, rows, dtype=self.weights.dtype)
        # On this machine's BLAS a (4H×H)·(H×n) GEMM with n = 3 is 2–3× slower than n
        # matrix-vector products on a block that stays in the last-level cache.
        for axis in range(axes):
            weight, vectors, result = self.weights[axis], hidden[axis], out[axis]
            for start in range(0, rows, self.block_rows):
                block = weight[start : start + self.block_rows]
                for j in range(count):
                    torch.mv(block, vectors[j], out=result[j, start : start + self.block_rows])
        return out.to(torch.float32)


class OnnxRecurrentProducts:
    def __init__(self, recurrent: torch.Tensor, precision: str = "fp32", threads: int = 1):
        """``recurrent``: (axes, 4H, H) W_hh matrices; ``threads``: onnxruntime's intra-op
        threads (1 leaves the other core to the next frame's CNN pass)."""
        import onnxruntime

        self.axes = recurrent.shape[0]
        model = _products_graph(recurrent.detach().to(torch.float32).numpy())
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
        if precision == "int8":
            model = _quantized(model)
        self.session = onnxruntime.InferenceSession(
            model.SerializeToString(), options, providers=["CPUExecutionProvider"]
        )

    def __call__(self, hidden: torch.Tensor) -> torch.Tensor:
        vectors = hidden.detach().to(torch.float32).numpy()
        feed = {f"hidden_{axis}": vectors[axis] for axis in range(self.axes)}
        return torch.from_numpy(np.stack(self.session.run(None, feed)))


def recurrent_products(
    recurrent: torch.Tensor, backend: str, precision: str, block_rows: int = 512
) -> TorchRecurrentProducts | OnnxRecurrentProducts:
    """The products for ``backend`` and ``precision``; an unsupported pair fails in one line."""
    if backend not in BACKENDS:
        raise ValueError(
            f"unknown products backend {backend!r}; choose one of {', '.join(BACKENDS)}"
        )
    supported = ONNX_PRECISIONS if backend == "onnxruntime" else tuple(TORCH_PRECISIONS)
    if precision not in supported:
        known = sorted(set(ONNX_PRECISIONS) | set(TORCH_PRECISIONS))
        if precision not in known:
            raise ValueError(f"unknown precision {precision!r}; choose one of {', '.join(known)}")
        raise ValueError(
            f"precision {precision} needs the "
            f"{'torch' if backend == 'onnxruntime' else 'onnxruntime'} products backend"
        )
    if backend == "torch":
        return TorchRecurrentProducts(recurrent, precision, block_rows)
    return OnnxRecurrentProducts(recurrent, precision)


def _products_graph(recurrent: np.ndarray):
    """One 2-D MatMul per axis (hidden_a (n, H) · W_hh_aᵀ (H, 4H)): onnxruntime pre-packs a
    2-D constant right-hand side, and measured a batched 3-D MatMul ~3× slower."""
    from onnx import TensorProto, helper, numpy_helper

    axes, rows, hidden = recurrent.shape
    nodes, weights, inputs, outputs = [], [], [], []
    for axis in range(axes):
        name = f"recurrent_{axis}"
        nodes.append(helper.make_node("MatMul", [f"hidden_{axis}", name], [f"gates_{axis}"]))
        weights.append(numpy_helper.from_array(np.ascontiguousarray(recurrent[axis].T), name))
        inputs.append(
            helper.make_tensor_value_info(f"hidden_{axis}", TensorProto.FLOAT, ["n", hidden])
        )
        outputs.append(
            helper.make_tensor_value_info(f"gates_{axis}", TensorProto.FLOAT, ["n", rows])
        )
    graph = helper.make_graph(nodes, "recurrent_products", inputs, outputs, weights)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def _quantized(model):
    """``model`` with int8 weights (onnxruntime's dynamic quantization works on files)."""
    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    quantizer_log = logging.getLogger()  # its advice to pre-process applies to conv nets
    level = quantizer_log.level
    with tempfile.TemporaryDirectory() as folder:
        source, target = Path(folder) / "fp32.onnx", Path(folder) / "int8.onnx"
        onnx.save(model, str(source))
        try:
            quantizer_log.setLevel(logging.ERROR)
            quantize_dynamic(str(source), str(target), weight_type=QuantType.QInt8)
        finally:
            quantizer_log.setLevel(level)
        return onnx.load(str(target))

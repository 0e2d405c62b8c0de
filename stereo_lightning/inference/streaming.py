"""The CNN-LSTM on a live stream: one CNN pass per new frame, not four.

The batch model sees a window of the last T = 4 frames and runs each axis's LSTM from a zero
state over it. Live, frame t closes the window that began at t − 3 and takes part in the
windows that began at t − 2, t − 1 and t; each of those needs exactly one more LSTM step, with
frame t's CNN output as its input. So the predictor keeps, per axis, the cell state of the
T − 1 windows still open and their recurrent pre-activations W_hh·h, already multiplied out:

    push(frame):  CNN(frame) → x_t (one value per axis)
                  gates = W_hh·h (kept) + w_ih·x_t + b     for the T − 1 open windows
                  gates = w_ih·x_t + b                      for the window opening now
                  (a zero state needs no W_hh·h: the first step is element-wise only)
                  → the closing window's h → Dense(1) per axis → Dense(3→3) → metres
    prepare():    W_hh·h for the T − 1 windows that stay open, per axis, as one product
                  of each 8192×2048 matrix with all T − 1 vectors, so the matrix is read
                  from memory once per frame instead of T − 1 times.

``push`` runs ``prepare`` first if the caller did not, so results are the same either way; a
caller with idle time between frames calls ``prepare()`` right after ``push`` and the next
``push`` costs one CNN pass plus element-wise work. The arithmetic is the batch model's, so
the output matches ``CNNLSTM`` on the same 4 frames (to float rounding; tested to 1e-5).

``overlap=True`` starts ``prepare`` on a worker thread the moment ``push`` has answered, so
with frames arriving back to back the products of one frame run beside the next frame's CNN
pass on the second core.

A CNN-LSTM with pose heads (docs/pose.md) streams them too: ``push`` then returns a dict of
``position``, ``attitude_deg`` (from this frame's pose CNN) and ``sigma_m`` (from the closing
window's LSTM states, three more dot products), whichever the network has.

``mode="window"`` is the plain alternative kept as a reference: a ring of the last 4 CNN
outputs and the head re-run over the window (3 recurrent steps per axis per frame).

The recurrent products run in onnxruntime by default (``products="onnxruntime"``: its GEMM
reads each matrix once for all windows, the fastest exact path measured here) or in torch
(``products="torch"``); see ``recurrent_products``. Reduced precision replaces, not joins, the
exact path, and the outputs are then no longer the batch model's: ``precision="int8"``
(onnxruntime; 8-bit weights, a quarter of the bytes) or ``precision="bf16"`` (torch; pays only
on CPUs with native bfloat16 — AVX512-BF16, AMX — and on this AVX2-only machine measured about
2× slower than fp32). ``fp32`` is the exact path.

The default (``precision=None``) follows the CPU (``stereo_lightning.machine.hardware``). Where it
multiplies bf16 natively (AMX, AVX512-BF16) the CNN runs with bf16 weights and the recurrent
products with 8-bit weights in onnxruntime: on the AMX machine, one core, the three
8192×2048 products took 2.1 ms in int8 against 13.5 ms in bf16 (torch's batched GEMM) and
17.4 ms in fp32, and int8 moved the demo's RMSE by 0.03 cm. Elsewhere the default is fp32,
exact. ``precision="fp32"`` is the exact path on any CPU; ``cnn_precision`` sets the CNN's
apart (default: fp32 on the exact path, else the CPU's default).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import torch

from stereo_lightning.inference.recurrent_products import recurrent_products
from stereo_lightning.inference.runtime import TorchCNNRunner
from stereo_lightning.machine.hardware import default_precision
from stereo_lightning.models.cnn_lstm import CNNLSTM
from stereo_lightning.models.preprocessing import network_input
from stereo_lightning.models.recurrent import lstm_gates_to_state

MODES = ("pipelined", "window")

CNNRunner = Callable[[np.ndarray | torch.Tensor], torch.Tensor]


class StreamingCNNLSTM:
    def __init__(
        self,
        model: CNNLSTM,
        *,
        mode: str = "pipelined",
        precision: str | None = None,
        products: str | None = None,
        cnn_precision: str | None = None,
        cnn_runner: CNNRunner | None = None,
        block_rows: int = 512,
        overlap: bool = False,
    ):
        if mode not in MODES:
            raise ValueError(f"unknown streaming mode {mode!r}; choose one of {', '.join(MODES)}")
        model = model.eval()
        if precision is None:  # the CPU's fastest path; exact where bf16 is not native
            native = default_precision() == "bf16"
            reduced = "bf16" if products == "torch" else "int8"  # what each backend offers
            precision = reduced if native else "fp32"
            cnn_precision = cnn_precision or ("bf16" if native else "fp32")
        products = products or ("torch" if precision == "bf16" else "onnxruntime")
        self.mode, self.precision, self.products = mode, precision, products
        self.pose = model if (model.attitude or model.uncertainty) else None
        self.steps = model.sequence_length
        self.input_size = model.cnn.input_size
        # The exact path stays exact; a reduced one runs the CNN at the CPU's default too.
        if cnn_precision is None:
            cnn_precision = "fp32" if precision == "fp32" else default_precision()
        self.cnn_precision = cnn_precision
        self.run_cnn = cnn_runner or TorchCNNRunner(model.cnn, precision=cnn_precision)
        with torch.no_grad():
            branches = list(model.head.axes.values())
            self.hidden = model.hidden_size
            self._recurrent_product = recurrent_products(
                torch.stack([b.lstm.weight_hh for b in branches]),  # (axes, 4H, H)
                products,
                precision,
                block_rows,
            )
            self.input_weight = torch.stack([b.lstm.weight_ih[:, 0] for b in branches])  # (3, 4H)
            self.bias = torch.stack([b.lstm.bias for b in branches])  # (3, 4H)
            self.readout_weight = torch.stack([b.readout.weight[0] for b in branches])  # (3, H)
            self.readout_bias = torch.cat([b.readout.bias for b in branches])  # (3,)
            self.sigma_weight = self.sigma_bias = None
            if model.uncertainty:
                self.sigma_weight = torch.stack([b.log_sigma.weight[0] for b in branches])
                self.sigma_bias = torch.cat([b.log_sigma.bias for b in branches])
            self.mix_weight = model.head.mix.weight.detach().clone()
            self.mix_bias = model.head.mix.bias.detach().clone()
            self.output_scaling = model.head.output_scaling  # standardised units → metres
        # With overlap, prepare() runs on a worker thread as soon as push() has answered, so
        # on two cores the next frame's CNN pass and the recurrent products run side by side
        # (torch releases the GIL in both).
        self._worker = (
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="lstm-prepare")
            if overlap and mode == "pipelined"
            else None
        )
        self._pending: Future | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the stream (e.g. after a gap in the frames)."""
        self._wait_for_products()
        axes, open_windows = 3, self.steps - 1
        self.frames_seen = 0
        self.recent_positions: deque[torch.Tensor] = deque(maxlen=self.steps)  # CNN outputs
        # Windows that have consumed 1, 2, …, T − 1 frames (oldest last). Zeros before the
        # stream has filled them: a zero cell state and a zero W_hh·h are the zero LSTM state.
        self.open_cells = torch.zeros(axes, open_windows, self.hidden)
        self.open_recurrent = torch.zeros(axes, open_windows, 4 * self.hidden)
        self._hidden_awaiting_product: torch.Tensor | None = None

    # ------------------------------------------------------------------ public

    def push(self, image: np.ndarray | torch.Tensor) -> np.ndarray | None:
        """One (C, H, W) difference image → (x, y, z) of this frame, or None while fewer than
        T frames have arrived."""
        with torch.inference_mode():
            outputs = self.run_cnn(image).to(torch.float32)
            position = outputs[:3]
            self._frame_attitude = outputs[3:9] if self.pose is not None else None
            self.recent_positions.append(position)
            self.frames_seen += 1
            if self.mode == "window":
                if self.frames_seen < self.steps:
                    return None
                window = torch.stack(list(self.recent_positions))
                return self._answer(*self._head_over_window(window))
            return self._advance(position)

    def push_pair(self, left: np.ndarray, right: np.ndarray) -> np.ndarray | None:
        """Left and right H×W×3 uint8 images of any size → ``push`` of their difference image,
        preprocessed exactly as in training."""
        _, height, width = self.input_size
        return self.push(network_input(left, right, height, width))

    def prepare(self) -> None:
        """The recurrent products the next frame needs (pipelined mode; idempotent). With
        ``overlap`` they are already under way: this waits for them."""
        self._wait_for_products()
        self._compute_products()  # a no-op when the background job has done it

    def close(self) -> None:
        """Stop the worker thread of ``overlap`` (the predictor stays usable without it)."""
        self._wait_for_products()
        if self._worker is not None:
            self._worker.shutdown()
            self._worker = None

    def __enter__(self) -> StreamingCNNLSTM:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # ------------------------------------------------------------------ internals

    def _wait_for_products(self) -> bool:
        """Wait for a background prepare, re-raising its error; False if none was running."""
        pending, self._pending = self._pending, None
        if pending is None:
            return False
        pending.result()
        return True

    def _compute_products(self) -> None:
        hidden = self._hidden_awaiting_product
        if hidden is None:
            return
        with torch.inference_mode():
            self.open_recurrent = self._recurrent_product(hidden)
        self._hidden_awaiting_product = None

    def _readout(self, final_hidden: torch.Tensor) -> torch.Tensor:
        per_axis = (self.readout_weight * final_hidden).sum(-1) + self.readout_bias
        return self.output_scaling(torch.addmv(self.mix_bias, self.mix_weight, per_axis)[None])[0]

    def _answer(self, position: torch.Tensor, final_hidden: torch.Tensor):
        """The push's answer: the position, or with pose heads the dict of every output."""
        if self.pose is None:
            return position.numpy()
        from stereo_lightning.models.pose import (
            LOG_SIGMA_RANGE,
            compose,
            matrix_to_euler,
            ray_rotation,
            six_d_to_matrix,
        )

        answer = {"position": position.numpy()}
        if self.pose.attitude:
            rotation = six_d_to_matrix(self._frame_attitude[None])
            if self.pose.cnn.allocentric:  # relative to the line of sight to the refined position
                rotation = compose(ray_rotation(position[None]), rotation)
            answer["attitude_deg"] = matrix_to_euler(rotation)[0].numpy()
        if self.sigma_weight is not None:
            log_sigma = (self.sigma_weight * final_hidden).sum(-1) + self.sigma_bias
            answer["sigma_m"] = self.pose.sigma_metres(log_sigma.clamp(*LOG_SIGMA_RANGE)).numpy()
        return answer

    def _advance(self, position: torch.Tensor) -> np.ndarray | None:
        self.prepare()
        input_part = self.input_weight * position[:, None] + self.bias  # (3, 4H)
        hidden, cells = lstm_gates_to_state(
            self.open_recurrent + input_part[:, None, :], self.open_cells
        )
        new_hidden, new_cell = lstm_gates_to_state(input_part[:, None, :], None)
        closing = hidden[:, -1]
        output = self._readout(closing) if self.frames_seen >= self.steps else None
        # Every open window moves one along; the closing one leaves, the new one enters.
        self.open_cells = torch.cat([new_cell, cells[:, :-1]], dim=1)
        self._hidden_awaiting_product = torch.cat([new_hidden, hidden[:, :-1]], dim=1)
        if self._worker is not None:
            self._pending = self._worker.submit(self._compute_products)
        return None if output is None else self._answer(output, closing)

    def _head_over_window(self, positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(T, 3) CNN outputs → (3,) position and the final (3, H) LSTM states: the head from a
        zero state over the window."""
        input_parts = self.input_weight * positions[:, :, None] + self.bias  # (T, 3, 4H)
        hidden, cell = lstm_gates_to_state(input_parts[0], None)
        for step in range(1, positions.shape[0]):
            recurrent = self._recurrent_product(hidden[:, None, :])[:, 0]
            hidden, cell = lstm_gates_to_state(recurrent + input_parts[step], cell)
        return self._readout(hidden), hidden

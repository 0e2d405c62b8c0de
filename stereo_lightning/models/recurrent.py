"""One LSTM layer in Keras's layout, and the cell step shared with the streaming predictor.

``torch.nn.LSTM`` keeps two bias vectors per gate (b_ih and b_hh); Keras, which the thesis used,
keeps one. The thesis's 50,386,959 head parameters count one, so this layer does too. The four
gate weights sit in one matrix (rows: input, forget, cell, output gates — the order of both
Keras and PyTorch), so a step is one matrix product.
"""

from __future__ import annotations

import torch
from torch import nn


def lstm_gates_to_state(
    gates: torch.Tensor, cell: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """(…, 4H) pre-activations and the previous cell state → (hidden, cell). ``cell=None`` is
    the zero state, where the forget gate has nothing to forget."""
    input_gate, forget_gate, candidate, output_gate = gates.chunk(4, dim=-1)
    new_cell = torch.sigmoid(input_gate) * torch.tanh(candidate)
    if cell is not None:
        new_cell = new_cell + torch.sigmoid(forget_gate) * cell
    return torch.sigmoid(output_gate) * torch.tanh(new_cell), new_cell


class KerasLSTM(nn.Module):
    """(B, T, input_size) → the last hidden state (B, hidden_size); zero initial state."""

    def __init__(self, input_size: int = 1, hidden_size: int = 2048):
        super().__init__()
        self.input_size, self.hidden_size = input_size, hidden_size
        self.weight_ih = nn.Parameter(torch.empty(4 * hidden_size, input_size))
        self.weight_hh = nn.Parameter(torch.empty(4 * hidden_size, hidden_size))
        self.bias = nn.Parameter(torch.empty(4 * hidden_size))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Keras's defaults: Glorot-uniform input kernel, orthogonal recurrent kernel, zero
        bias except the forget gate's, which starts at 1 (``unit_forget_bias``)."""
        if self.weight_hh.is_meta:
            return
        nn.init.xavier_uniform_(self.weight_ih)
        nn.init.orthogonal_(self.weight_hh)
        with torch.no_grad():
            self.bias.zero_()
            self.bias[self.hidden_size : 2 * self.hidden_size] = 1.0

    def forward(self, sequence: torch.Tensor) -> torch.Tensor:
        input_part = nn.functional.linear(sequence, self.weight_ih, self.bias)  # (B, T, 4H)
        # First step from the zero state: no recurrent product to compute.
        hidden, cell = lstm_gates_to_state(input_part[:, 0], None)
        for step in range(1, sequence.shape[1]):
            gates = torch.addmm(input_part[:, step], hidden, self.weight_hh.t())
            hidden, cell = lstm_gates_to_state(gates, cell)
        return hidden

"""Key points as heat maps with sub-pixel offsets, and back (torch).

A network's output for one image is K heat-map logits and 2K offsets on a grid of ``stride``
pixels. Pixel coordinates follow the datasets' convention (origin at the top-left corner of
the top-left pixel), so cell (i, j) covers [j·s, (j+1)·s) in u and its centre is (j + ½)·s.
Targets: a Gaussian of ``sigma_cells`` around each visible landmark's exact cell position
(peak 1 at the nearest cell), and that cell's offset to the exact position. Decoding takes the
peak cell, adds its offset, and reads the landmark's σ from the spread of the heat map around
the peak (in pixels), which the fit downstream weights the landmark by.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

SPREAD_WINDOW = 5  # cells around the peak whose mass gives the spread
MIN_SIGMA_PX = 0.25


def cell_coordinates(pixels: torch.Tensor, stride: int) -> torch.Tensor:
    """Pixels (..., 2) → continuous cell coordinates (..., 2) in which cell j's centre is j."""
    return pixels / stride - 0.5


def heatmap_targets(
    pixels: torch.Tensor, visible: torch.Tensor, grid: tuple[int, int], stride: int,
    sigma_cells: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:  # fmt: skip
    """For (N, K, 2) landmark pixels and (N, K) visibility on a (H, W) grid: heat maps
    (N, K, H, W), the offset targets (N, K, 2), the peak cells (N, K, 2) as (row, column) and
    whether each landmark has a peak on the grid (N, K)."""
    height, width = grid
    cells = cell_coordinates(pixels, stride)
    peak = torch.round(cells)
    on_grid = visible & (peak[..., 0] >= 0) & (peak[..., 0] < width)
    on_grid &= (peak[..., 1] >= 0) & (peak[..., 1] < height)
    columns = torch.arange(width, device=pixels.device, dtype=pixels.dtype)
    rows = torch.arange(height, device=pixels.device, dtype=pixels.dtype)
    du = (columns.view(1, 1, 1, -1) - cells[..., 0, None, None]) ** 2
    dv = (rows.view(1, 1, -1, 1) - cells[..., 1, None, None]) ** 2
    gauss = torch.exp(-(du + dv) / (2 * sigma_cells**2))
    # The peak cell is exactly 1 (the focal loss's positive), the rest below it.
    at_peak = (columns.view(1, 1, 1, -1) == peak[..., 0, None, None]) & (
        rows.view(1, 1, -1, 1) == peak[..., 1, None, None]
    )
    heat = torch.where(at_peak, torch.ones_like(gauss), gauss * 0.999)
    heat = heat * on_grid[..., None, None]
    offsets = cells - peak
    peak_rc = torch.stack([peak[..., 1], peak[..., 0]], dim=-1).long()
    return heat, offsets, peak_rc, on_grid


def focal_loss(logits: torch.Tensor, targets: torch.Tensor, alpha=2.0, beta=4.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss over heat maps, per positive."""
    probability = torch.sigmoid(logits.float()).clamp(1e-4, 1 - 1e-4)
    positive = targets >= 1.0
    positive_loss = -torch.log(probability) * (1 - probability) ** alpha
    negative_loss = -torch.log(1 - probability) * probability**alpha * (1 - targets) ** beta
    total = torch.where(positive, positive_loss, negative_loss).sum()
    return total / positive.sum().clamp(min=1)


def offset_loss(
    offsets: torch.Tensor, target: torch.Tensor, peak_rc: torch.Tensor, on_grid: torch.Tensor
) -> torch.Tensor:
    """L1 between the predicted offsets (N, 2K, H, W) at each peak cell and the targets."""
    n, k = target.shape[:2]
    predicted = offsets.float().view(n, k, 2, *offsets.shape[-2:])
    batch = torch.arange(n, device=offsets.device)[:, None].expand(n, k)
    landmark = torch.arange(k, device=offsets.device)[None, :].expand(n, k)
    rows = peak_rc[..., 0].clamp(0, offsets.shape[-2] - 1)
    columns = peak_rc[..., 1].clamp(0, offsets.shape[-1] - 1)
    at_peak = predicted[batch, landmark, :, rows, columns]  # (N, K, 2)
    error = (at_peak - target).abs().sum(-1) * on_grid
    return error.sum() / on_grid.sum().clamp(min=1)


def decode(logits: torch.Tensor, offsets: torch.Tensor, stride: int):
    """(N, K, H, W) logits and (N, 2K, H, W) offsets → pixels (N, K, 2), confidence (N, K)
    (the peak's probability) and σ in pixels (N, K) from the heat map's spread at the peak."""
    n, k, height, width = logits.shape
    flat = logits.float().view(n, k, -1)
    best = flat.argmax(-1)
    rows, columns = best // width, best % width
    confidence = torch.sigmoid(flat.gather(-1, best[..., None])[..., 0])
    predicted = offsets.float().view(n, k, 2, height, width)
    batch = torch.arange(n, device=logits.device)[:, None].expand(n, k)
    landmark = torch.arange(k, device=logits.device)[None, :].expand(n, k)
    delta = predicted[batch, landmark, :, rows, columns]
    cells = torch.stack([columns, rows], dim=-1).float() + delta
    pixels = (cells + 0.5) * stride

    # Spread: the heat map's own probabilities in a window around the peak, as a density.
    half = SPREAD_WINDOW // 2
    padded = F.pad(torch.sigmoid(logits.float()), (half, half, half, half))
    # The window's cells in one gather: (N, K, window²), row-major as the grid below.
    span = torch.arange(SPREAD_WINDOW, device=logits.device)
    window_rows = (rows[..., None, None] + span[:, None]).expand(n, k, SPREAD_WINDOW, SPREAD_WINDOW)
    window_cols = (columns[..., None, None] + span[None, :]).expand(n, k, SPREAD_WINDOW,
                                                                     SPREAD_WINDOW)  # fmt: skip
    window = padded[batch[..., None, None], landmark[..., None, None], window_rows, window_cols]
    window = window.reshape(n, k, -1)
    grid = torch.arange(SPREAD_WINDOW, device=logits.device, dtype=torch.float32) - half
    dr, dc = torch.meshgrid(grid, grid, indexing="ij")
    weights = window / window.sum(-1, keepdim=True).clamp(min=1e-8)
    variance = (weights * (dr.reshape(-1) ** 2 + dc.reshape(-1) ** 2)).sum(-1) / 2
    sigma = torch.sqrt(variance).mul(stride).clamp(min=MIN_SIGMA_PX)
    return pixels, confidence, sigma

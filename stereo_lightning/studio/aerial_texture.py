"""Aerial-looking ground imagery, generated deterministically from a seed (pure numpy).

The thesis put "satellite imagery below the receiver aircraft". Real imagery cannot ship with the
project, so this draws a farmland landscape at a real scale: fields of different crops with
plough stripes and hedges, woods, roads, a meandering river and a few towns with street grids
and roofs. The default tile is 2048 px at 4 m per pixel (8.192 km square); it is periodic (every
feature wraps around the edges), so the renderer repeats it over a larger ground plane without
seams. The same (seed, size, scale) always gives the same pixels.

`cached_aerial_png()` writes the tile once as a PNG (stdlib zlib, so Blender's own Python can
run it too) and reuses it from the cache folder afterwards.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

METRES_PER_PIXEL = 4.0
TILE_PX = 2048
GENERATOR_VERSION = 2  # bump when the pixels change, so old cache files are not reused

# sRGB 8-bit colours as a satellite sees them: low saturation, mid-dark.
CROPS = np.array(
    [
        (196, 178, 116),  # ripe wheat
        (176, 160, 104),  # barley
        (98, 124, 62),  # young maize
        (82, 108, 56),  # potatoes
        (118, 140, 80),  # pasture
        (140, 112, 82),  # ploughed soil
        (122, 98, 74),  # wet soil
        (166, 152, 118),  # stubble
        (106, 130, 92),  # grass
    ],
    dtype=np.float32,
)
FOREST = np.array((52, 70, 42), dtype=np.float32)
WATER = np.array((46, 64, 70), dtype=np.float32)
ROAD = np.array((122, 120, 114), dtype=np.float32)
TOWN_GROUND = np.array((146, 143, 134), dtype=np.float32)
ROOFS = np.array(
    [(154, 84, 62), (132, 74, 58), (108, 108, 110), (84, 84, 90), (182, 176, 166), (96, 112, 78)],
    dtype=np.float32,
)


def _periodic_noise(rng: np.random.Generator, n: int, feature_px: float) -> np.ndarray:
    """Zero-mean, unit-std smooth noise on an n×n torus with features of about feature_px.

    Smooth fields are drawn on a coarser torus (still >= 4 cells a feature) and upsampled, so
    a field of kilometre features over a 2048² tile costs a 256² FFT, not a 2048² one."""
    coarse = n
    while coarse % 2 == 0 and coarse >= 128 and feature_px * coarse / n >= 8:
        coarse //= 2
    feature = feature_px * coarse / n
    white = rng.standard_normal((coarse, coarse)).astype(np.float32)
    ky = np.fft.fftfreq(coarse)[:, None]
    kx = np.fft.rfftfreq(coarse)[None, :]
    lowpass = np.exp(-((kx**2 + ky**2) * (np.pi * feature) ** 2 / 2)).astype(np.float32)
    field = np.fft.irfft2(np.fft.rfft2(white) * lowpass, s=(coarse, coarse)).astype(np.float32)
    field = _upsample_periodic(field, n // coarse)
    return (field - field.mean()) / (field.std() + 1e-12)


def _upsample_periodic(field: np.ndarray, factor: int) -> np.ndarray:
    """Bilinear upsampling on the torus: fine cell i sits at coarse position (i + 0.5)/f − 0.5,
    between coarse cells floor() and floor() + 1, both taken modulo the size."""
    if factor == 1:
        return field
    m = field.shape[0]
    position = (np.arange(m * factor, dtype=np.float32) + 0.5) / factor - 0.5
    low = np.floor(position)
    frac = (position - low).astype(np.float32)
    low = low.astype(np.int64) % m
    high = (low + 1) % m
    field = field[low] * (1 - frac)[:, None] + field[high] * frac[:, None]
    return field[:, low] * (1 - frac)[None, :] + field[:, high] * frac[None, :]


def _partition(rng: np.random.Generator, total: float, low: float, high: float) -> np.ndarray:
    """Cut [0, total) into pieces of length in [low, high]; returns the inner edges."""
    edges, position = [], 0.0
    while total - position > high:
        position += rng.uniform(low, high)
        edges.append(position)
    if edges and total - edges[-1] < low:
        edges.pop()  # the last piece would be a sliver: merge it into its neighbour
    return np.array(edges)


def _piece(edges: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Which piece of a `_partition` each value falls in; the last piece and the first are one
    field across the tile's edge, so the seam is not a boundary."""
    piece = np.searchsorted(edges, values)
    piece[piece == len(edges)] = 0
    return piece


def _wrapped(delta: np.ndarray, period: float) -> np.ndarray:
    return (delta + period / 2) % period - period / 2


@dataclass(frozen=True)
class _Tile:
    """One tile being drawn: its random stream (every layer draws from it in a fixed order),
    its size and the east/north metres of every pixel."""

    rng: np.random.Generator
    n: int
    mpp: float

    @property
    def extent(self) -> float:
        return self.n * self.mpp

    @property
    def coords(self) -> np.ndarray:
        return (np.arange(self.n, dtype=np.float32) + 0.5) * self.mpp

    def noise(self, feature_m: float) -> np.ndarray:
        return _periodic_noise(self.rng, self.n, max(feature_m / self.mpp, 0.5))


def aerial_image(seed: int, size_px: int = TILE_PX, metres_per_pixel: float = METRES_PER_PIXEL):
    """A periodic size_px² aerial tile, uint8 RGB (sRGB); rows run along y, columns along x."""
    if size_px < 64 or metres_per_pixel <= 0:
        raise ValueError("aerial texture: size_px must be >= 64 and metres_per_pixel > 0")
    tile = _Tile(np.random.default_rng([GENERATOR_VERSION, int(seed)]), int(size_px),
                 float(metres_per_pixel))  # fmt: skip
    ex, ny = np.meshgrid(tile.coords, tile.coords)  # east (x) and north (y) of each pixel, m
    # Field boundaries wander a little, as hedges do.
    warp_x, warp_y = tile.noise(350.0) * 12.0, tile.noise(350.0) * 12.0
    wx, wy = (ex + warp_x) % tile.extent, (ny + warp_y) % tile.extent
    image, column_edges = _fields(tile, wx, wy)
    # Woods: where a slow noise field is high, with a canopy texture of single trees.
    woods = tile.noise(700.0) > 1.05
    canopy = 1.0 + 0.18 * tile.noise(6.0)
    image[woods] = FOREST * canopy[woods][:, None]
    roads = _roads(tile, column_edges, wx, wy)
    image[roads] = ROAD
    _river(tile, image, ny, roads)
    for _ in range(tile.rng.integers(3, 6)):
        _town(tile, image)
    # Light and haze vary slowly over kilometres; sensor grain at the pixel.
    shade = 1.0 + 0.06 * tile.noise(1500.0)
    shade += 0.03 * tile.rng.standard_normal((tile.n, tile.n)).astype(np.float32)
    image *= shade[..., None]
    return np.clip(image, 0, 255).astype(np.uint8)


def _fields(tile: _Tile, wx: np.ndarray, wy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fields: columns of random width, each cut into rows of random length (periodic because
    the pieces tile [0, extent) exactly), striped by their crop, hedged where they meet.
    Returns the image and the columns' edges (some roads run along them)."""
    rng, n = tile.rng, tile.n
    column_edges = _partition(rng, tile.extent, 180.0, 650.0)
    column = _piece(column_edges, wx)
    parcel = np.zeros((n, n), dtype=np.int64)
    for c in range(len(column_edges) + 1):
        in_column = column == c
        row_edges = _partition(rng, tile.extent, 120.0, 520.0)
        parcel[in_column] = c * 1000 + _piece(row_edges, wy[in_column])
    parcel_ids, parcel_index = np.unique(parcel, return_inverse=True)
    parcel_index = parcel_index.reshape(n, n)
    count = len(parcel_ids)
    crop = rng.integers(0, len(CROPS), count)
    brightness = rng.uniform(0.9, 1.1, count).astype(np.float32)
    stripe_period = rng.uniform(6.0, 14.0, count).astype(np.float32)
    stripe_vertical = rng.random(count) < 0.5
    along_y = stripe_vertical[parcel_index]
    phase = np.where(along_y, wx, wy) / stripe_period[parcel_index]
    stripes = 1.0 + 0.05 * np.sin(2 * np.pi * phase, dtype=np.float32)
    image = CROPS[crop][parcel_index] * (brightness[parcel_index] * stripes)[..., None]
    # Hedges: a darker line wherever the parcel changes between neighbouring pixels.
    border = (parcel_index != np.roll(parcel_index, 1, axis=0)) | (
        parcel_index != np.roll(parcel_index, 1, axis=1)
    )
    image[border] *= 0.72
    return image, column_edges


def _roads(tile: _Tile, column_edges: np.ndarray, wx: np.ndarray, wy: np.ndarray) -> np.ndarray:
    """Roads along some field-column edges and along a few straight east-west lines."""
    rng, extent = tile.rng, tile.extent
    road_half_width = 4.0
    road_edges = np.sort(column_edges[rng.random(len(column_edges)) < 0.35])
    roads = np.zeros((tile.n, tile.n), dtype=bool)
    if len(road_edges):
        # Distance to the nearest road edge on the torus: neighbours from searchsorted.
        ring = np.concatenate([road_edges - extent, road_edges, road_edges + extent])
        after = np.searchsorted(ring, wx)
        nearest = np.minimum(np.abs(ring[after] - wx), np.abs(wx - ring[after - 1]))
        roads |= nearest < road_half_width
    for _ in range(rng.integers(2, 4)):
        row_distance = np.abs(_wrapped(wy - rng.uniform(0, extent), extent))
        roads |= row_distance < road_half_width
    return roads


def _river(tile: _Tile, image: np.ndarray, ny: np.ndarray, roads: np.ndarray) -> None:
    """A river meandering west to east: sines with whole periods across the tile keep it
    periodic; trees along its banks, roads crossing it on bridges."""
    rng, extent = tile.rng, tile.extent
    centre_y = np.full(tile.n, rng.uniform(0, extent), dtype=np.float32)
    for k in range(1, 5):
        centre_y += (
            rng.uniform(120.0, 400.0)
            / k
            * np.sin(2 * np.pi * k * tile.coords / extent + rng.uniform(0, 2 * np.pi))
        )
    half_width = 22.0 + 8.0 * tile.noise(500.0)
    distance = np.abs(_wrapped(ny - centre_y[None, :], extent))
    image[(distance < half_width + 10.0) & ~roads] = FOREST * 1.1  # riparian trees
    image[distance < half_width] = (
        WATER * (1.0 + 0.04 * tile.noise(60.0))[distance < half_width][:, None]
    )


def _town(tile: _Tile, image: np.ndarray) -> None:
    """A town: a noisy blob around a centre, filled with street grids and roofs, drawn in a
    window around the centre (wrapping over the edges) rather than on the whole tile."""
    rng, n, mpp, extent, coords = tile.rng, tile.n, tile.mpp, tile.extent, tile.coords
    cx, cy = rng.uniform(0, extent, 2)
    radius = rng.uniform(300.0, 850.0)
    angle = rng.uniform(0, np.pi / 2)
    spacing = rng.uniform(70.0, 110.0)
    salt = int(rng.integers(1 << 30))
    edge_noise = tile.noise(400.0)
    half = min(int(2.0 * radius / mpp) + 1, n // 2)
    rows = (int(cy / mpp) + np.arange(-half, half)) % n
    cols = (int(cx / mpp) + np.arange(-half, half)) % n
    window = np.ix_(rows, cols)
    dx = _wrapped(coords[cols][None, :] - cx, extent)
    dy = _wrapped(coords[rows][:, None] - cy, extent)
    inside = np.hypot(dx, dy) < radius * (1.0 + 0.25 * edge_noise[window])
    # Town-local axes rotated by `angle`; streets every `spacing` metres both ways.
    u = dx * np.cos(angle) + dy * np.sin(angle)
    v = -dx * np.sin(angle) + dy * np.cos(angle)
    street = (np.abs(_wrapped(u, spacing)) < 5.0) | (np.abs(_wrapped(v, spacing)) < 5.0)
    plot = 22.0  # building plots within each block
    plot_u, plot_v = np.floor(u / plot).astype(np.int64), np.floor(v / plot).astype(np.int64)
    plot_hash = (plot_u * 73856093) ^ (plot_v * 19349663) ^ salt
    roof = ROOFS[plot_hash % len(ROOFS)]
    in_plot = (np.abs(_wrapped(u, plot)) < plot / 2 - 3.0) & (
        np.abs(_wrapped(v, plot)) < plot / 2 - 3.0
    )
    built = (plot_hash // 7) % 5 != 0  # some plots are yards
    town = np.where((in_plot & built)[..., None], roof, TOWN_GROUND)
    town = np.where(street[..., None], ROAD * 0.95, town)
    patch = image[window]
    patch[inside] = town[inside]
    image[window] = patch


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an 8-bit RGB PNG with the standard library only; atomically (tmp, then rename)."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"write_png: expected an (H, W, 3) array, got {rgb.shape}")
    height, width = rgb.shape[:2]
    rows = np.concatenate([np.zeros((height, 1), np.uint8), rgb.reshape(height, -1)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + chunk(b"IEND", b"")
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_bytes(png)
    os.replace(tmp, path)


def cached_aerial_png(
    cache_dir: Path, seed: int, size_px: int = TILE_PX, metres_per_pixel: float = METRES_PER_PIXEL
) -> Path:
    """The tile's PNG in cache_dir, generated on first use."""
    name = (
        f"aerial-v{GENERATOR_VERSION}-seed{int(seed)}-{int(size_px)}px-{metres_per_pixel:g}mpp.png"
    )
    path = Path(cache_dir) / name
    if not path.is_file():
        write_png(path, aerial_image(seed, size_px, metres_per_pixel))
    return path

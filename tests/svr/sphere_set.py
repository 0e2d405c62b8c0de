"""A sphere-like dataset for the SVR tests: the sphere set's rig, a red ball on the thesis's 4 m
grid, drawn in numpy."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa

from stereo_lightning.dataset.frame_records import append_frame
from stereo_lightning.dataset.manifest import schema_for
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.testing import manifest_row, write_card_only, write_manifest

REPO = Path(__file__).resolve().parents[2]
SPHERE_RADIUS_M = 1.0
HFOV_DEG = 52.5  # a 1 m sphere's field for ~229 grid points (configs/render/sphere.yaml: 4 m, 63°)
TINY = (64, 36)


def focal_px(width: int) -> float:
    return width / 2 / np.tan(np.radians(HFOV_DEG) / 2)


# --- a sphere-like dataset: the sphere set's rig, a red ball on the thesis's 4 m grid ---


def sphere_positions(size: tuple[int, int], radius: float = SPHERE_RADIUS_M) -> np.ndarray:
    """Thesis 2.2.1: x = 20, 24, …, 44 m; on each plane y and z sweep in 4 m steps from the
    lowest whole metre at which the ball is whole in both cameras (y = ±1 m)."""
    width, height = size
    focal = focal_px(width)
    positions = []
    for x in range(20, 45, 4):
        r_px = focal * radius / x
        half_y = (width / 2 - r_px) * x / focal - 1.0  # the baseline narrows the common field
        half_z = (height / 2 - r_px) * x / focal
        for z in np.arange(np.ceil(-half_z), half_z + 1e-9, 4.0):
            for y in np.arange(np.ceil(-half_y), half_y + 1e-9, 4.0):
                positions.append((x, y, z))
    return np.array(positions, dtype=np.float64)


def draw_sphere(position, camera_y: float, size: tuple[int, int], radius: float) -> np.ndarray:
    """RGB uint8: a shaded red disc with an anti-aliased rim on a grey-blue background."""
    width, height = size
    focal = focal_px(width)
    x, y, z = position
    u = width / 2 - focal * (y - camera_y) / x
    v = height / 2 - focal * z / x
    r_px = focal * radius / x
    rows, cols = np.mgrid[0:height, 0:width] + 0.5
    distance = np.hypot(cols - u, rows - v)
    coverage = np.clip(r_px - distance + 0.5, 0.0, 1.0)[..., None]
    shade = np.sqrt(np.clip(1 - (distance / max(r_px, 1e-6)) ** 2, 0, 1))[..., None]
    ball = np.array([200.0, 12.0, 10.0]) * (0.45 + 0.55 * shade)
    background = np.array([70.0, 90.0, 120.0])
    return np.round(coverage * ball + (1 - coverage) * background).astype(np.uint8)


def write_sphere_dataset(
    root: Path,
    count: int,
    size: tuple[int, int] = TINY,
    radius: float = SPHERE_RADIUS_M,
    seed: int = 0,
    splits: tuple[str, ...] = ("train", "holdout", "test"),
    name: str = "sphere",
) -> Path:
    """`count` positions drawn from the grid; 10 % test, 10 % holdout, the rest train."""
    rng = np.random.default_rng(seed)
    grid = sphere_positions(size, radius)
    positions = grid[np.sort(rng.choice(len(grid), size=min(count, len(grid)), replace=False))]
    n = len(positions)
    n_small = max(2, round(0.1 * n))
    labels = np.array(
        [splits[0]] * (n - 2 * n_small) + [splits[1]] * n_small + [splits[2]] * n_small
    )
    rng.shuffle(labels)
    rows = {field: [] for field in schema_for(name).names}
    for sample_id, (position, split) in enumerate(zip(positions, labels, strict=True)):
        paths = []
        for side, camera_y in (("left", 1.0), ("right", -1.0)):
            rel = f"images/{sample_id:05d}_{side}.png"
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            image = draw_sphere(position, camera_y, size, radius)
            cv2.imwrite(str(root / rel), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            paths.append(rel)
        append_frame(root, paths)
        values = manifest_row(sample_id, split, position, paths)
        for field, value in values.items():
            rows[field].append(value)
    write_manifest(root, pa.Table.from_pydict(rows, schema=schema_for(name)), shards=1)
    card = {"name": name, "camera": StereoRig(*size, HFOV_DEG, 2.0).card()}
    write_card_only(root, card)
    return root


TINY_GRID = [
    "--cells",
    "8",
    "--bins",
    "5",
    "--blocks",
    "1,2",
    "--pca",
    "none,0.9",
    "--C",
    "30",
    "--kernels",
    "rbf",
    "--jobs",
    "1",
]

"""The receiver's model point cloud: points and outward normals sampled on its surfaces.

ICP aligns the sensed cloud with this one, so it must be the very geometry the renderer drew:
it is sampled from the parts of its family in ``stereo_lightning.studio.receivers`` (the
renderer builds its Blender meshes from the same vertices), uniformly by area, with a fixed
seed. The cloud is in the receiver's body frame, whose origin is the label's reference point,
so the translation ICP finds *is* the estimated position.

On disk (``<dataset>/receiver_points.npy``): float32 (N, 6), columns x, y, z, nx, ny, nz; the
same as ASCII PLY (``receiver_points.ply``) for viewers. That is the dataset's first family; a
dataset that mixes families also has ``receiver_points-<family>.npy`` (and ``.ply``) for each.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_POINTS = 30_000
DEFAULT_SEED = 0
NPY_NAME = "receiver_points.npy"
PLY_NAME = "receiver_points.ply"


@dataclass(frozen=True)
class ModelCloud:
    points: np.ndarray  # (N, 3) body frame, metres
    normals: np.ndarray  # (N, 3) unit, outward

    def __post_init__(self):
        if (
            self.points.ndim != 2
            or self.points.shape[1] != 3
            or self.normals.shape != self.points.shape
        ):
            raise ValueError("a model cloud needs (N, 3) points and (N, 3) normals")
        if len(self.points) == 0:
            raise ValueError("a model cloud needs at least one point")


def triangles_of(vertices: np.ndarray, faces: Iterable[tuple[int, ...]]) -> np.ndarray:
    """Fan-triangulate convex polygons: (T, 3, 3) corner coordinates, winding kept."""
    corners = [(face[0], face[k], face[k + 1]) for face in faces for k in range(1, len(face) - 1)]
    return np.asarray(vertices, dtype=float)[np.asarray(corners)]


def sample_triangles(triangles: np.ndarray, count: int, rng: np.random.Generator) -> ModelCloud:
    """``count`` points uniform over the union of the triangles' areas, with face normals."""
    edge1 = triangles[:, 1] - triangles[:, 0]
    edge2 = triangles[:, 2] - triangles[:, 0]
    cross = np.cross(edge1, edge2)
    doubled_area = np.linalg.norm(cross, axis=1)
    keep = doubled_area > 1e-12  # degenerate fan triangles (poles, collapsed caps)
    triangles, edge1, edge2 = triangles[keep], edge1[keep], edge2[keep]
    cross, doubled_area = cross[keep], doubled_area[keep]
    chosen = rng.choice(len(triangles), size=count, p=doubled_area / doubled_area.sum())
    a, b = rng.random(count), rng.random(count)
    outside = a + b > 1  # fold the unit square onto the triangle
    a[outside], b[outside] = 1 - a[outside], 1 - b[outside]
    points = triangles[chosen, 0] + a[:, None] * edge1[chosen] + b[:, None] * edge2[chosen]
    normals = cross[chosen] / doubled_area[chosen, None]
    return ModelCloud(points, normals)


def sample_parts(parts, count: int = DEFAULT_POINTS, seed: int = DEFAULT_SEED) -> ModelCloud:
    """Sample the surfaces of parts with ``mesh() -> (vertices, faces)`` (aircraft.Part)."""
    triangles = np.concatenate([triangles_of(*part.mesh()) for part in parts])
    return sample_triangles(triangles, count, np.random.default_rng(seed))


def receiver_cloud(
    count: int = DEFAULT_POINTS, seed: int = DEFAULT_SEED, family: str = "a10"
) -> ModelCloud:
    """A procedural family's cloud (body frame, reference point at the origin)."""
    from stereo_lightning.studio.receivers import family as receiver_family

    return sample_parts(receiver_family(family).parts, count, seed)


def cloud_names(family: str | None = None) -> tuple[str, str]:
    """The .npy and .ply names: the dataset's own (None) or one family's of a mixed set."""
    if family is None:
        return NPY_NAME, PLY_NAME
    return f"receiver_points-{family}.npy", f"receiver_points-{family}.ply"


def save_cloud(cloud: ModelCloud, folder: Path, family: str | None = None) -> tuple[Path, Path]:
    """Write the .npy and .ply of ``cloud_names(family)`` into ``folder`` (atomically)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = np.hstack([cloud.points, cloud.normals]).astype(np.float32)
    npy_name, ply_name = cloud_names(family)
    npy, ply = folder / npy_name, folder / ply_name
    tmp = folder / f".{npy_name}.tmp-{os.getpid()}.npy"
    try:
        np.save(tmp, data)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        if error.errno is None:  # numpy's short write ("N requested and M written"): disk full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(npy)) from error
        raise
    os.replace(tmp, npy)
    header = "\n".join(
        [
            "ply",
            "format ascii 1.0",
            "comment stereo_lightning receiver model cloud, body frame, metres",
            f"element vertex {len(data)}",
            *(f"property float {name}" for name in ("x", "y", "z", "nx", "ny", "nz")),
            "end_header",
        ]
    )
    tmp = folder / f".{ply_name}.tmp-{os.getpid()}"
    try:
        with open(tmp, "w") as handle:
            handle.write(header + "\n")
            np.savetxt(handle, data, fmt="%.5f")
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk leaves no temporary to clear up
        raise
    os.replace(tmp, ply)
    return npy, ply


def load_cloud(path: Path) -> ModelCloud:
    """Read a receiver_points.npy written by ``save_cloud``."""
    path = Path(path)
    try:
        data = np.load(path)
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: not a readable .npy file ({error})") from error
    if data.ndim != 2 or data.shape[1] != 6:
        raise ValueError(
            f"{path}: expected an (N, 6) array of x, y, z, nx, ny, nz, got {data.shape}"
        )
    return ModelCloud(data[:, :3].astype(float), data[:, 3:].astype(float))

"""A frame's depth pass: one EXR channel of metres along the camera's optical axis."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_depth(path: Path) -> np.ndarray:
    """The H×W depth map (float64, metres) of a depth EXR (docs/reference/data-format.md)."""
    import OpenEXR

    with OpenEXR.File(str(path)) as exr:
        channels = exr.channels()
        name = next(iter(channels))
        return np.asarray(channels[name].pixels, dtype=np.float64)

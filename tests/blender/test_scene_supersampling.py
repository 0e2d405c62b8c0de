"""The Workbench colour image's anti-aliasing (blender/scene/studio.py SUPERSAMPLE) and the
render workers' thread share (blender/render_job.py worker_environment).

bpy runs only in a subprocess (conftest.run_python), at 64×36.
"""

import json

import numpy as np
import OpenEXR
from PIL import Image

from blender.render_job import worker_environment
from tests.helpers import run_python

# Renders one left image through the studio (2×2 supersampled), then the same view at 2× with
# no anti-aliasing as linear float EXR: the reference the studio's image must be the mean of.
SUPERSAMPLED_AND_RAW = """
import json, sys
from pathlib import Path
import bpy
from blender.scene import StudioScene, compat
from blender.scene.studio import SUPERSAMPLE
from stereo_lightning.studio.config import config_from_dict
out = Path(sys.argv[1])
config = config_from_dict({"name": "t", "camera": {"resolution": [64, 36]},
                           "scene": {"subject": "receiver", "boom": True,
                                     "ground": {"enabled": True}}})
scene = StudioScene(config)
scene.render_pair((14.0, 1.0, -1.5), (3.0, -2.0, 4.0), left=out / "l.png", right=out / "r.png")
render = scene.scene.render
scene.scene.camera = scene.cameras["left"]
scene.scene.display.render_aa = "OFF"
render.resolution_percentage = 100 * SUPERSAMPLE
render.use_compositing = False
settings = render.image_settings
settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGB", "32"
render.filepath = str(out / "raw.exr")
bpy.ops.render.render(write_still=True)
print("INFO " + json.dumps({"factor": SUPERSAMPLE, "downscaling": compat.DOWNSCALING_COMPOSITOR}))
"""


def linear_to_srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def test_the_colour_image_is_the_linear_mean_of_each_2x2_block_of_a_2x_render(tmp_path):
    result = run_python(["-c", SUPERSAMPLED_AND_RAW, str(tmp_path)])
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads(next(x for x in result.stdout.splitlines() if x.startswith("INFO "))[5:])
    assert info == {"factor": 2, "downscaling": True}, "bpy 5.0 supersamples 2×2"
    with OpenEXR.File(str(tmp_path / "raw.exr")) as exr:
        channels = exr.channels()
        raw = channels["RGB"].pixels if "RGB" in channels else None
        if raw is None:
            raw = np.dstack([channels[c].pixels for c in "RGB"])
    assert raw.shape == (72, 128, 3)
    mean = raw.reshape(36, 2, 64, 2, 3).mean(axis=(1, 3))
    expected = np.round(linear_to_srgb(mean) * 255).astype(int)
    image = np.asarray(Image.open(tmp_path / "l.png").convert("RGB")).astype(int)
    assert image.shape == (36, 64, 3)
    difference = np.abs(image - expected)
    # Rounding of values a hair from .5 apart, nothing else: no shift, no other filter.
    assert difference.max() <= 1 and (difference > 0).mean() < 0.01
    # Not any one sample of each block: the receiver's and boom's edges are blended.
    point_sampled = np.round(linear_to_srgb(raw[::2, ::2]) * 255).astype(int)
    assert (np.abs(image - point_sampled).max(axis=2) > 8).mean() > 0.02


def test_workers_share_the_cores_between_their_rasterisers(monkeypatch):
    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    assert worker_environment(2, cores=2)["LP_NUM_THREADS"] == "1"
    assert worker_environment(2, cores=8)["LP_NUM_THREADS"] == "4"
    assert worker_environment(3, cores=2)["LP_NUM_THREADS"] == "1"
    assert worker_environment(1, cores=2)["LP_NUM_THREADS"] == "2"
    assert worker_environment(2, cores=2)["PYTHONUNBUFFERED"] == "1"
    monkeypatch.setenv("LP_NUM_THREADS", "3")  # the caller's choice wins
    assert worker_environment(2, cores=2)["LP_NUM_THREADS"] == "3"

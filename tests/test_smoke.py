"""The stack imports and renders: bpy's Workbench through EGL, torch and lightning."""

import numpy as np
from PIL import Image

from tests.helpers import run_python

RENDER_ONE_FRAME = """
import sys, bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "BLENDER_WORKBENCH"
scene.render.resolution_x, scene.render.resolution_y = 64, 36
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = "PNG"
scene.display.shading.color_type = "MATERIAL"
bpy.ops.mesh.primitive_cube_add(size=2, location=(0, 0, 0))
material = bpy.data.materials.new("red")
material.diffuse_color = (1, 0, 0, 1)
bpy.context.object.data.materials.append(material)
camera = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
scene.collection.objects.link(camera)
camera.location = (6, 0, 0)
camera.rotation_euler = (1.5708, 0, 1.5708)
scene.camera = camera
scene.render.filepath = sys.argv[1]
bpy.ops.render.render(write_still=True)
"""


def test_bpy_renders_a_frame_that_is_not_blank(tmp_path):
    out = tmp_path / "frame.png"
    result = run_python(["-c", RENDER_ONE_FRAME, str(out)])
    assert result.returncode == 0, result.stderr[-2000:]
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape == (36, 64, 3)
    red = (image[..., 0] > 120) & (image[..., 1] < 80)
    assert 0.05 < red.mean() < 0.95, "the red cube should fill part, not all, of the frame"


def test_torch_and_lightning_import_and_run():
    import lightning
    import torch

    assert tuple(int(p) for p in lightning.__version__.split(".")[:3]) >= (2, 6, 4)
    layer = torch.nn.Linear(4, 2)
    assert layer(torch.ones(1, 4)).shape == (1, 2)

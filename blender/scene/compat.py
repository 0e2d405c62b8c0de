"""Every difference between the Blender versions this project runs on, in one place.

Verified against bpy 5.0.1 (the pip wheel, `.venv/bin/python`) and Debian's Blender 3.4.1
(`blender -b --factory-startup --python-exit-code 1 -P ...`). Everything else in blender/scene
calls these helpers instead of testing versions itself. The differences:

- Compositor tree: 3.4 has `scene.use_nodes` + `scene.node_tree`; 5.0 removed both and takes a
  `CompositorNodeTree` node group in `scene.compositing_node_group`.
- File Output node: 3.4 has `base_path` and `file_slots` and appends the frame number
  (`<path>0001.exr`); 5.0 has `directory`, `file_name` and `file_output_items` (one input per
  item) and names the file `<file_name><item name>.exr`. Its format defaults to multilayer EXR
  (`media_type`), which must be switched to a plain image first.
- Single-channel EXR: 5.0 writes colour_mode 'BW' as one channel 'V'; 3.4 refuses 'BW' for EXR
  (the enum lists it but rejects it), so depth goes out as three equal channels 'R', 'G', 'B'.
  Readers take the first channel (see `read_depth_channel` in tests/blender/test_scene.py).
- Materials and worlds: 3.4 starts them with `use_nodes = False`; 5.0 always has a node tree and
  deprecates `use_nodes` (setting it warns). Principled BSDF: 'Base Color' and 'Roughness'
  exist in both; other inputs were renamed in 4.0 and are not used.
- Cycles denoising: Debian's 3.4 is built without OpenImageDenoise; the wheel has it. Denoising
  is off in both (it also biases sub-pixel edges, which the labels depend on).
- Render engines: 'BLENDER_WORKBENCH' and 'CYCLES' in both. EEVEE ('BLENDER_EEVEE'; named
  'BLENDER_EEVEE_NEXT' in 4.2–4.4) renders through software GL here at ~25 s a frame and is
  not offered.
- View transform: the default is 'Filmic' in 3.4 and 'AgX' in 5.0; 'Standard' exists in both
  and is what the studio uses, so colours come out as configured.
- Compositor output size: 5.0's File Output node writes an image at its input's size; 3.4's
  writes every image at the render's size (a smaller input sits centred on a black canvas), so
  the 2×2 supersampling (studio.SUPERSAMPLE) is 5.0-only; under 3.4 the studio falls back to
  Workbench's own 8-sample anti-aliasing.
- OBJ import: `bpy.ops.wm.obj_import` in both (3.4 also had the old `import_scene.obj`).
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy

VERSION = tuple(bpy.app.version)
VERSION_STRING = bpy.app.version_string

ENGINES = {"workbench": "BLENDER_WORKBENCH", "cycles": "CYCLES"}
# Whether a File Output node writes its input at the input's size. 5.0 does (a render at 2×
# shrunk by a Scale node comes out at 1×); 3.4 puts the shrunk image, centred, on a canvas of
# the render's size, whatever the Scale node's space or the tree's execution mode.
DOWNSCALING_COMPOSITOR = VERSION >= (5, 0)


def engine_identifier(name: str) -> str:
    if name not in ENGINES:
        raise ValueError(f"render.engine: unknown engine {name!r}; use one of {sorted(ENGINES)}")
    return ENGINES[name]


def ensure_node_tree(datablock):
    """The node tree of a material or world, creating it on versions that start without one."""
    if datablock.node_tree is None:
        datablock.use_nodes = True
    return datablock.node_tree


def compositor_tree(scene):
    """A fresh, empty compositor node tree attached to the scene."""
    if hasattr(scene, "compositing_node_group"):  # 5.0+
        tree = bpy.data.node_groups.new("studio_compositor", "CompositorNodeTree")
        scene.compositing_node_group = tree
        return tree
    scene.use_nodes = True
    tree = scene.node_tree
    for node in list(tree.nodes):
        tree.nodes.remove(node)
    return tree


def _new_file_output(tree, name: str, file_format: str, item_type: str):
    """A File Output node writing one plain image (not multilayer); returns (node, its input)."""
    node = tree.nodes.new("CompositorNodeOutputFile")
    node.name = node.label = name
    fmt = node.format
    if hasattr(fmt, "media_type"):  # 5.0+: default is multilayer EXR
        fmt.media_type = "IMAGE"
    fmt.file_format = file_format
    if hasattr(node, "file_output_items"):  # 5.0+
        node.file_output_items.clear()
        node.file_output_items.new(item_type, name)
    return node, node.inputs[0]


def new_float_file_output(tree, name: str):
    """A File Output node writing one float channel as 32-bit EXR; returns (node, its input)."""
    node, socket = _new_file_output(tree, name, "OPEN_EXR", "FLOAT")
    fmt = node.format
    try:
        fmt.color_mode = "BW"
    except TypeError:  # 3.4 rejects BW for EXR
        fmt.color_mode = "RGB"
    fmt.color_depth = "32"
    fmt.exr_codec = "ZIP"
    return node, socket


def new_png_file_output(tree, name: str, compression: int):
    """A File Output node writing an 8-bit RGB PNG through the scene's view transform (as a
    render is saved); returns (node, its input)."""
    node, socket = _new_file_output(tree, name, "PNG", "RGBA")
    fmt = node.format
    fmt.color_mode, fmt.color_depth, fmt.compression = "RGB", "8", int(compression)
    if hasattr(node, "save_as_render"):  # 5.0+; 3.4 always applies the view transform
        node.save_as_render = True
    return node, socket


def new_downscale(tree, factor: int):
    """A Scale node shrinking its input by an integer `factor` with bilinear filtering (5.0+:
    see DOWNSCALING_COMPOSITOR). At 1/2 each output pixel centre falls on the corner shared by
    a 2×2 block of input pixels, so bilinear sampling there is exactly the block's mean (the
    box filter of 2×2 supersampling), in linear light."""
    node = tree.nodes.new("CompositorNodeScale")
    node.inputs["Type"].default_value = "Relative"
    node.inputs["Interpolation"].default_value = "Bilinear"
    node.inputs["X"].default_value = node.inputs["Y"].default_value = 1.0 / factor
    return node


def point_file_output(node, directory: Path, stem: str) -> None:
    """Make the File Output node write into `directory`, with a name starting with `stem`."""
    if hasattr(node, "directory"):  # 5.0+
        node.directory = str(directory)
        node.file_name = stem
    else:
        node.base_path = str(directory)
        node.file_slots[0].path = stem


def written_file_output(directory: Path, stem: str) -> Path:
    """The single file the File Output node wrote for `stem`: 5.0 appends the item's name,
    3.4 the frame number (and either adds '.exr' only if render.use_file_extension is on)."""
    found = [
        Path(directory) / name
        for name in os.listdir(directory)
        if name.startswith(stem)  # no ".exr" when render.use_file_extension is off
    ]
    if len(found) != 1:
        raise RuntimeError(f"expected one EXR named {stem}* in {directory}, found {found}")
    return found[0]


def configure_cycles(scene, samples: int) -> None:
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.samples = int(samples)
    cycles.use_denoising = False
    cycles.use_adaptive_sampling = False  # equal noise for every frame and both cameras
    cycles.seed = 0
    # Sun and sky light a convex aircraft over ground far below: direct light and a bounce or
    # two carry the picture; the default 12 bounces only cost time.
    cycles.max_bounces = 4
    cycles.diffuse_bounces = 2
    cycles.glossy_bounces = 2
    cycles.transmission_bounces = cycles.volume_bounces = 0
    cycles.transparent_max_bounces = 2
    cycles.caustics_reflective = cycles.caustics_refractive = False


def shade_smooth(mesh, flags) -> None:
    mesh.polygons.foreach_set("use_smooth", [bool(f) for f in flags])

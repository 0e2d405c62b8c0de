"""StudioScene: the whole Blender scene, built once per process; per sample only poses change.

    scene = StudioScene(config)            # any object with the contract's attribute paths
    scene.render_pair(position=(x, y, z), rotation_deg=(roll, pitch, yaw),
                      left=Path, right=Path, left_depth=None, right_depth=None,
                      left_mask=None, right_mask=None)

Outputs: 8-bit RGB PNGs (Workbench's 2×2 supersampled, see SUPERSAMPLE); depth as a 32-bit
float OpenEXR of planar depth (metres along +X, the optical axis, through each pixel's centre;
1e10 where nothing is hit; one channel 'V' under bpy 5.0, three equal channels under Blender
3.4: read the first); masks as 8-bit grey PNGs (255 receiver, 128 boom, 0 else;
see build.MASK_*), rendered without anti-aliasing so every pixel is one class.

World frame and rig per docs/thesis.md §1 and the config contract; the subject's label position is
its reference point (the sphere's centre; the procedural receiver's bounding-box centre, see
stereo_lightning/studio/aircraft.py; for an imported model, `receiver.reference_point_m`).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import bpy
from mathutils import Matrix

from blender.scene import build, compat
from blender.scene.quiet import quiet_render
from blender.scene.receiver import build_receiver, show_family
from stereo_lightning.studio import aerial_texture
from stereo_lightning.studio.boom import boom_parts
from stereo_lightning.studio.camera import StereoRig
from stereo_lightning.studio.config import asset_path
from stereo_lightning.studio.rig_error import RightCameraError
from stereo_lightning.studio.scene_draws import PROCEDURAL_PREFIX, SceneDraw, texture_choices

CAMERA_EULER = (math.radians(90.0), 0.0, math.radians(-90.0))  # looks along +X, +Z up
# Anti-aliasing of the Workbench colour image: sub-pixel edges carry the depth signal
# (docs/thesis.md §1).
# Workbench's own (render_aa '5', '8', ...: jittered redraws, accumulated) costs ~65 ms of CPU
# a sample at 640×360 on the CPU rasteriser ('8': ~1.1 CPU-s a pair), and its jitter pattern
# shifts the whole image by ~0.1 px. Rendering at 2× without it and averaging each 2×2 block
# in linear light (the compositor) costs ~0.4 CPU-s a pair, unshifted, with sphere centroids
# and disparities as precise as '8' (0.013 vs 0.014 px RMS disparity at 640×360:
# `scripts/bench_render.py --only quality`). Masks and depth stay 1× renders without it.
SUPERSAMPLE = 2  # 1 (Workbench's own anti-aliasing only) or 2
WORKBENCH_AA = "OFF"  # render_aa of the colour render, on top of SUPERSAMPLE
FALLBACK_AA = "8"  # where the compositor cannot shrink (Blender 3.4): Workbench's, as precise
PNG_COMPRESSION = 15  # percent: fast to write, still lossless
DEFAULT_CACHE = Path(tempfile.gettempdir()) / "stereo_lightning-cache"


@dataclass(frozen=True)
class PairFiles:
    """Where one pair's files go: both images, and each camera's depth and mask if wanted."""

    left: Path
    right: Path
    left_depth: Path | None = None
    right_depth: Path | None = None
    left_mask: Path | None = None
    right_mask: Path | None = None

    def sides(self) -> tuple[tuple[str, Path, Path | None, Path | None], ...]:
        """(camera, image, depth, mask) of each camera, left first."""
        return (
            ("left", self.left, self.left_depth, self.left_mask),
            ("right", self.right, self.right_depth, self.right_mask),
        )


def _copied(value):
    """A plain value as it is; a bpy array (a colour) as a tuple of its values, not a view."""
    return value if isinstance(value, str | int | float) else tuple(value)


@contextmanager
def _attributes_set(changes) -> Iterator[None]:
    """Set each (object, attribute, value) of ``changes``, and put back what was there."""
    saved = [(target, name, _copied(getattr(target, name))) for target, name, _ in changes]
    for target, name, value in changes:
        setattr(target, name, value)
    try:
        yield
    finally:
        for target, name, value in saved:
            setattr(target, name, value)


class StudioScene:
    def __init__(
        self,
        config,
        cache_dir: Path | None = None,
        workbench_aa: str = WORKBENCH_AA,
        supersample: int = SUPERSAMPLE,
    ):
        self.config = config
        if supersample not in (1, 2):
            raise ValueError(f"supersample: 1 or 2, got {supersample!r}")
        if supersample > 1 and not compat.DOWNSCALING_COMPOSITOR:
            supersample, workbench_aa = 1, FALLBACK_AA
        self._workbench_aa = workbench_aa
        self.cache_dir = Path(cache_dir) if cache_dir else DEFAULT_CACHE
        self.blender_version = compat.VERSION_STRING
        scene_cfg = config.scene
        self._engine = compat.engine_identifier(config.render.engine)
        # Cycles anti-aliases through its samples and pixel filter.
        self._supersample = supersample if self._engine == "BLENDER_WORKBENCH" else 1
        if scene_cfg.subject not in ("receiver", "sphere"):
            raise ValueError(f"scene.subject: unknown subject {scene_cfg.subject!r}")

        bpy.ops.wm.read_factory_settings(use_empty=True)
        self.scene = bpy.context.scene
        self._configure_render()
        self._build_world()
        self.cameras = self._build_rig()
        if scene_cfg.subject == "sphere":
            self.subject, self._bodies = self._build_sphere(), {}
        else:
            self.subject, self._bodies = build_receiver(self.scene, scene_cfg.receiver)
        self.boom = self._build_boom() if scene_cfg.boom else None
        self.ground = self._build_ground() if scene_cfg.ground.enabled else None
        self._depth_node, self._colour_node = self._build_compositor()
        self._tag_mask_colours()

    # -- per sample ------------------------------------------------------------------------
    def render_pair(
        self,
        position,
        rotation_deg=(0.0, 0.0, 0.0),
        *,
        right_error=None,
        scene_draw: SceneDraw | None = None,
        receiver_family: str | None = None,
        **files: Path | None,
    ) -> None:
        """Pose the subject (reference point at `position`, rotated R = Rz·Ry·Rx by
        (roll, pitch, yaw) degrees about it), place the right camera where a calibration
        error puts it (``right_error``: a RightCameraError; None, the nominal rig) and write
        both cameras' files (``files``: the fields of PairFiles, ``left=`` and ``right=``
        at least). ``scene_draw``: the sequence's ground, sun and sky
        (stereo_lightning/studio/scene_draws.py); None keeps the config's fixed ones.
        ``receiver_family``: which procedural family to show (None: the config's first)."""
        pair = PairFiles(**files)
        self.subject.location = tuple(float(v) for v in position)
        self.subject.rotation_euler = tuple(math.radians(float(a)) for a in rotation_deg)
        if right_error is not None and not isinstance(right_error, RightCameraError):
            right_error = RightCameraError.from_values(right_error)  # (roll, pitch, yaw, scale)
        self._place_right_camera(right_error or RightCameraError())
        show_family(self._bodies, receiver_family)
        if scene_draw is not None:
            if not isinstance(scene_draw, SceneDraw):
                scene_draw = SceneDraw(**scene_draw)
            self._place_ground(scene_draw)
            self._light(scene_draw)
        for side, image, depth, mask in pair.sides():
            self.scene.camera = self.cameras[side]
            self._render_image(Path(image), None if depth is None else Path(depth))
            if mask is not None:
                self._render_mask(Path(mask))

    def _place_right_camera(self, error: RightCameraError) -> None:
        if error == self._right_error:
            return
        pose = self._nominal_rig.with_error(error).blender_pose("right")
        self.cameras["right"].matrix_world = Matrix([list(row) for row in pose])
        self._right_error = error

    def _render_image(self, path: Path, depth: Path | None) -> None:
        if self._supersample == 1:
            # One render: the image as Blender saves it, depth from the same render.
            self._set_compositor_outputs(depth=depth)
            settings = self.scene.render.image_settings
            settings.file_format, settings.color_mode, settings.color_depth = "PNG", "RGB", "8"
            settings.compression = PNG_COMPRESSION
            self._render_to(path)
            self._collect_compositor_outputs(depth=depth)
            return
        # The image at SUPERSAMPLE× the size, shrunk by the compositor, which writes the PNG.
        self.scene.render.resolution_percentage = 100 * self._supersample
        try:
            self._set_compositor_outputs(colour=path)
            self._render_composited()
            self._collect_compositor_outputs(colour=path)
        finally:
            self.scene.render.resolution_percentage = 100
        if depth is not None:
            # Depth of each pixel's centre ray, as with Workbench's anti-aliasing (its first,
            # unjittered sample): the 2×2 render has no sample there, so one render at 1×.
            display, saved_aa = self.scene.display, self.scene.display.render_aa
            display.render_aa = "OFF"
            try:
                self._set_compositor_outputs(depth=depth)
                self._render_composited()
                self._collect_compositor_outputs(depth=depth)
            finally:
                display.render_aa = saved_aa

    def _set_compositor_outputs(self, colour: Path | None = None, depth: Path | None = None):
        """Mute the File Output nodes not wanted; aim the others at a temporary name."""
        self.scene.render.use_compositing = colour is not None or depth is not None
        for node, target in ((self._colour_node, colour), (self._depth_node, depth)):
            node.mute = target is None
            if target is not None:
                compat.point_file_output(node, target.parent, self._output_stem(node))

    def _collect_compositor_outputs(self, colour: Path | None = None, depth: Path | None = None):
        for node, target in ((self._colour_node, colour), (self._depth_node, depth)):
            if target is not None:
                stem = self._output_stem(node)
                os.replace(compat.written_file_output(target.parent, stem), target)

    @staticmethod
    def _output_stem(node) -> str:
        return f".tmp-{os.getpid()}-{node.name}-"

    def _render_composited(self) -> None:
        """A render whose files are all written by the compositor's File Output nodes."""
        with quiet_render():
            bpy.ops.render.render(write_still=False)

    def _render_mask(self, path: Path) -> None:
        """Workbench, flat object colours, no anti-aliasing, no ground, black world."""
        scene, shading = self.scene, self.scene.display.shading
        flat = [
            (scene.render, "engine", "BLENDER_WORKBENCH"),
            (shading, "light", "FLAT"),
            (shading, "color_type", "OBJECT"),
            (shading, "show_shadows", False),
            (shading, "show_specular_highlight", False),
            (scene.display, "render_aa", "OFF"),
            (scene.world, "color", (0.0, 0.0, 0.0)),
        ]
        with _attributes_set(flat):
            scene.render.use_compositing = False
            scene.render.resolution_percentage = 100
            if self.ground is not None:
                self.ground.hide_render = True
            settings = scene.render.image_settings
            settings.file_format, settings.color_mode, settings.color_depth = "PNG", "BW", "8"
            try:
                self._render_to(path)
            finally:
                if self.ground is not None:
                    self.ground.hide_render = False

    def _render_to(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.scene.render.filepath = str(path.resolve())
        with quiet_render():
            bpy.ops.render.render(write_still=True)
        if not path.is_file():
            raise RuntimeError(f"Blender did not write {path}")

    # -- built once ------------------------------------------------------------------------
    def _configure_render(self) -> None:
        scene, render = self.scene, self.scene.render
        width, height = (int(v) for v in self.config.camera.resolution)
        render.resolution_x, render.resolution_y = width, height
        render.resolution_percentage = 100
        render.pixel_aspect_x = render.pixel_aspect_y = 1.0
        render.use_motion_blur = False
        # No render metadata (date, render time, ...) in the files: same frame, same bytes.
        for flag in dir(render):
            if flag.startswith("use_stamp"):
                setattr(render, flag, False)
        render.use_file_extension = False  # write exactly the path asked for
        render.use_compositing = False
        render.use_sequencer = False
        render.film_transparent = False
        render.dither_intensity = 0.0  # no noise added to 8-bit output (masks stay exact)
        render.engine = self._engine
        scene.view_settings.view_transform = "Standard"  # colours as configured
        scene.view_settings.look = "None"
        scene.view_settings.exposure = 0.0
        scene.view_settings.gamma = 1.0
        scene.display.render_aa = self._workbench_aa
        shading = scene.display.shading
        shading.light = "STUDIO"
        shading.color_type = "TEXTURE"  # material colour, or the active image node's texture
        # Camera-space studio light (the usual front-lit look); both cameras share an orientation,
        # so they see the same lighting.
        shading.use_world_space_lighting = False
        shading.show_cavity = False
        shading.show_object_outline = False
        shading.show_specular_highlight = self.config.render.workbench_specular
        # Workbench's shadow volumes double the frame time on the CPU rasteriser and add little
        # here (the ground is hundreds of metres below); studio light alone shades the body.
        shading.show_shadows = False
        if self._engine == "CYCLES":
            compat.configure_cycles(scene, self.config.render.cycles_samples)
        scene.view_layers[0].use_pass_z = True

    def _build_world(self) -> None:
        sun_cfg = self.config.scene.sun
        world = bpy.data.worlds.new("sky")
        compat.ensure_node_tree(world)
        self.scene.world = world
        light = bpy.data.lights.new("sun", "SUN")
        light.angle = math.radians(0.53)  # the sun's disc: soft shadow edges
        self.sun = build.link(self.scene, bpy.data.objects.new("sun", light))
        self._aim_sun(sun_cfg.elevation_deg, sun_cfg.azimuth_deg, sun_cfg.strength)
        self._set_sky(self.config.scene.sky_color[:3])
        self._light_draw = None

    def _set_sky(self, colour) -> None:
        sky = tuple(float(c) for c in colour)
        world = self.scene.world
        world.color = sky  # Workbench's background
        background = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
        background.inputs["Color"].default_value = (*sky, 1.0)
        background.inputs["Strength"].default_value = 1.0

    def _aim_sun(self, elevation_deg: float, azimuth_deg: float, strength: float) -> None:
        # Direction towards the sun: azimuth from +X towards +Y, elevation above the horizon.
        elevation, azimuth = math.radians(elevation_deg), math.radians(azimuth_deg)
        towards = (
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        )
        self.scene.display.light_direction = towards  # Workbench's shadow direction
        self.sun.data.energy = float(strength)
        # A sun shines along its local −Z; aim −Z opposite to `towards`.
        self.sun.rotation_euler = (0.0, math.pi / 2 - elevation, azimuth)

    def _build_rig(self) -> dict:
        camera_cfg = self.config.camera
        cameras = {}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            data = bpy.data.cameras.new(f"camera_{side}")
            data.type = "PERSP"
            data.lens_unit = "FOV"
            data.sensor_fit = "HORIZONTAL"
            data.angle = math.radians(float(camera_cfg.hfov_deg))
            data.shift_x = data.shift_y = 0.0
            data.clip_start = 0.1  # the boom, nearest, is over a metre away; depth precision
            data.clip_end = self._clip_end()
            data.dof.use_dof = False
            obj = build.link(self.scene, bpy.data.objects.new(f"camera_{side}", data))
            obj.location = (0.0, sign * float(camera_cfg.baseline_m) / 2.0, 0.0)
            obj.rotation_mode = "XYZ"
            obj.rotation_euler = CAMERA_EULER
            cameras[side] = obj
        self.scene.camera = cameras["left"]
        self._nominal_rig = StereoRig.from_config(camera_cfg)
        self._right_error = RightCameraError()
        return cameras

    def _clip_end(self) -> float:
        ground = self.config.scene.ground
        if not ground.enabled:
            return 10_000.0
        return 2.0 * (float(ground.size_m) + float(ground.depth_below_m))

    def _build_sphere(self):
        scene_cfg = self.config.scene
        anchor = build.empty(self.scene, "subject")
        anchor.rotation_mode = "XYZ"
        mesh = build.uv_sphere_mesh("sphere", float(scene_cfg.sphere_radius_m))
        # Matte: a specular highlight would read as "not red" to a colour threshold and move
        # the centroid the sphere experiments measure.
        matte = build.colour_material("sphere", scene_cfg.sphere_color, roughness=1.0)
        mesh.materials.append(matte)
        sphere = build.link(self.scene, bpy.data.objects.new("sphere", mesh))
        sphere.parent = anchor
        return anchor

    def _build_boom(self):
        mesh = build.mesh_from_parts("boom", boom_parts(), {})
        return build.link(self.scene, bpy.data.objects.new("boom", mesh))

    def _build_ground(self):
        ground_cfg = self.config.scene.ground
        size, depth = float(ground_cfg.size_m), float(ground_cfg.depth_below_m)
        self._ground_materials = {name: self._ground_material(name)
                                  for name in texture_choices(self.config)}  # fmt: skip
        first = next(iter(self._ground_materials))
        material, self._metres_per_uv = self._ground_materials[first]
        repeats = (size / self._metres_per_uv, size / self._metres_per_uv)
        # Starts `depth` behind the cameras (the lowest ray meets the ground well ahead).
        mesh = build.ground_mesh("ground", -depth, size - depth, size / 2, -depth, repeats)
        mesh.materials.append(material)
        self._ground_uvs = [tuple(d.uv) for d in mesh.uv_layers[0].data]
        # The UV under the rig (world x = y = 0), about which a drawn turn turns the texture.
        self._uv_under_rig = (depth / self._metres_per_uv, size / 2 / self._metres_per_uv)
        self._ground_draw = None
        return build.link(self.scene, bpy.data.objects.new("ground", mesh))

    def _ground_material(self, name: str):
        """The material showing one texture choice and the metres one UV unit spans."""
        size = float(self.config.scene.ground.size_m)
        if name.startswith(PROCEDURAL_PREFIX):  # a tile repeated over the plane
            seed = int(name[len(PROCEDURAL_PREFIX) :])
            path = aerial_texture.cached_aerial_png(self.cache_dir, seed)
            metres, repeat = aerial_texture.TILE_PX * aerial_texture.METRES_PER_PIXEL, True
        else:  # a user's image covers the whole plane once
            path = asset_path(name, "scene.ground.texture")
            metres, repeat = size, False
        image = bpy.data.images.load(str(path), check_existing=True)
        return build.image_material(f"ground {name}", image, uv_repeat=repeat), metres

    def _place_ground(self, draw: SceneDraw) -> None:
        """The sequence's texture, slid and turned about the point under the rig, at its
        depth. An affine map of the UVs: exact on the plane's four corners."""
        key = (draw.ground_texture, draw.ground_offset_x_m, draw.ground_offset_y_m,
               draw.ground_rotation_deg, draw.ground_depth_m)  # fmt: skip
        if self.ground is None or key == self._ground_draw:
            return
        material, metres = self._ground_materials[draw.ground_texture]
        mesh = self.ground.data
        mesh.materials[0] = material
        scale = self._metres_per_uv / metres  # another texture spans other metres per UV
        angle = math.radians(draw.ground_rotation_deg)
        cos, sin = math.cos(angle), math.sin(angle)
        cu, cv = (c * scale for c in self._uv_under_rig)
        du, dv = draw.ground_offset_x_m / metres, draw.ground_offset_y_m / metres
        for data, (u, v) in zip(mesh.uv_layers[0].data, self._ground_uvs, strict=True):
            u, v = u * scale - cu, v * scale - cv
            data.uv = (cos * u - sin * v + cu + du, sin * u + cos * v + cv + dv)
        self.ground.location.z = float(self.config.scene.ground.depth_below_m) - draw.ground_depth_m
        mesh.update()
        self._ground_draw = key

    def _light(self, draw: SceneDraw) -> None:
        key = (draw.sun_elevation_deg, draw.sun_azimuth_deg, draw.sun_strength, draw.sky_color)
        if key == self._light_draw:
            return
        self._aim_sun(draw.sun_elevation_deg, draw.sun_azimuth_deg, draw.sun_strength)
        self._set_sky(draw.sky_color)
        self._light_draw = key

    def _build_compositor(self):
        """Two File Output nodes, muted until wanted: planar depth (EXR) and the colour image
        shrunk by SUPERSAMPLE (PNG; used when supersampling)."""
        tree = compat.compositor_tree(self.scene)
        layers = tree.nodes.new("CompositorNodeRLayers")
        depth, socket = compat.new_float_file_output(tree, "depth")
        tree.links.new(layers.outputs["Depth"], socket)
        colour, socket = compat.new_png_file_output(tree, "colour", PNG_COMPRESSION)
        if self._supersample > 1:
            shrink = compat.new_downscale(tree, self._supersample)
            tree.links.new(layers.outputs["Image"], shrink.inputs["Image"])
            tree.links.new(shrink.outputs[0], socket)
        else:
            tree.links.new(layers.outputs["Image"], socket)
        depth.mute = colour.mute = True
        return depth, colour

    def _tag_mask_colours(self) -> None:
        """Object colours for the mask render: receiver/sphere white, boom grey, rest black."""
        for obj in self.scene.objects:
            if obj.type != "MESH":
                continue
            if obj is self.boom:
                obj.color = build.MASK_BOOM
            elif obj is self.ground:
                obj.color = (0.0, 0.0, 0.0, 1.0)
            else:
                obj.color = build.MASK_RECEIVER

"""The receiver aircraft: the procedural families of receivers.py, or the user's model.

Either way the result is one empty, `subject`, whose origin is the receiver's reference point
(the label position) and whose rotation is the sample's (roll, pitch, yaw). An imported model
hangs under a second empty that applies the config's scale, then rotation_deg, then moves
reference_point_m (a point in the model frame after scale and rotation) onto the origin.

The model frame is the model as Blender's importers bring it in with their default options:
glTF and OBJ (Y-up files) arrive turned to Z-up, (x, y, z) -> (x, −z, y); .blend files keep
their coordinates. Every imported mesh counts as receiver in the masks.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy

from blender.scene import build
from stereo_lightning.studio.config import asset_path
from stereo_lightning.studio.receivers import family

PROCEDURAL = "procedural"


def build_receiver(scene, receiver_cfg) -> tuple:
    """(the anchor, {family name: its body object}); every procedural family of the config
    is built once, and ``show_family`` picks the one a sequence drew."""
    anchor = build.empty(scene, "subject")
    anchor.rotation_mode = "XYZ"
    if str(receiver_cfg.model) == PROCEDURAL:
        bodies = {}
        for name in receiver_cfg.families:
            mesh = build.mesh_from_parts(f"receiver_{name}", family(name).parts, {})
            body = build.link(scene, bpy.data.objects.new(f"receiver_{name}", mesh))
            body.parent = anchor
            bodies[name] = body
        show_family(bodies, receiver_cfg.families[0])
        return anchor, bodies
    path = asset_path(receiver_cfg.model, "scene.receiver.model")
    model_frame = build.empty(scene, "receiver_model_frame", parent=anchor)
    model_frame.rotation_mode = "XYZ"
    model_frame.rotation_euler = tuple(math.radians(float(a)) for a in receiver_cfg.rotation_deg)
    model_frame.scale = (float(receiver_cfg.scale),) * 3
    model_frame.location = tuple(-float(v) for v in receiver_cfg.reference_point_m)
    imported = _import_model(scene, path, receiver_cfg.object_name)
    meshes = [obj for obj in imported if obj.type == "MESH"]
    if not meshes:
        raise ValueError(f"scene.receiver.model: {path} holds no mesh object")
    for obj in imported:
        if obj.parent is None or obj.parent not in imported:
            obj.parent = model_frame  # keeps the import transform as the local one
        if obj.type == "CAMERA" or obj.type == "LIGHT":
            obj.hide_render = True  # a model's own cameras and lamps are not part of it
    for obj in meshes:
        for slot in obj.material_slots:
            if slot.material is not None:
                _copy_base_colour_to_viewport(slot.material)
    return anchor, {}


def show_family(bodies: dict, name: str | None) -> None:
    """Render only the body of family ``name`` (None: a user's model, nothing to pick)."""
    if name is None or not bodies:
        return
    if name not in bodies:
        raise ValueError(f"receiver family {name!r} was not built (built: {', '.join(bodies)})")
    for other, body in bodies.items():
        body.hide_render = other != name


def _import_model(scene, path: Path, object_name) -> list:
    before = set(bpy.data.objects)
    suffix = path.suffix.lower()
    if suffix == ".blend":
        _append_from_blend(scene, path, object_name)
    elif suffix in (".glb", ".gltf"):
        bpy.ops.import_scene.gltf(filepath=str(path))
    elif suffix == ".obj":
        bpy.ops.wm.obj_import(filepath=str(path))
    elif suffix == ".fbx":
        bpy.ops.import_scene.fbx(filepath=str(path))
    else:
        raise ValueError(
            f"scene.receiver.model: unsupported file type {suffix!r} "
            "(use .blend, .glb, .gltf, .obj or .fbx)"
        )
    imported = [obj for obj in bpy.data.objects if obj not in before]
    for obj in imported:
        if obj.name not in scene.collection.all_objects:
            scene.collection.objects.link(obj)
    return imported


def _append_from_blend(scene, path: Path, object_name) -> None:
    with bpy.data.libraries.load(str(path), link=False) as (source, target):
        available = list(source.objects)
        if object_name:
            if object_name not in available:
                raise ValueError(
                    f"scene.receiver.object_name: {object_name!r} is not an object of {path} "
                    f"(it has {', '.join(sorted(available)) or 'none'})"
                )
            target.objects = [object_name]
        else:
            target.objects = available


def _copy_base_colour_to_viewport(material) -> None:
    """Workbench shows material.diffuse_color; imported materials often set only the nodes."""
    tree = material.node_tree
    if tree is None:
        return
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeBsdfPrincipled":
            base = node.inputs["Base Color"]
            if not base.is_linked:
                material.diffuse_color = tuple(base.default_value)
            return

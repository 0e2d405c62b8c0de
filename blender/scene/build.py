"""Blender data from pure geometry: meshes from `Part`s, materials both engines read.

Workbench takes an object's colour from `material.diffuse_color` (MATERIAL and TEXTURE colour
types) and, in TEXTURE mode, the image of the material's active Image Texture node; Cycles
reads the node tree. Every material here sets both, so the engines agree.
"""

from __future__ import annotations

import bmesh
import bpy

from blender.scene import compat

# Mask colours (object colour, read by Workbench's OBJECT colour type, linear RGB). Through the
# 'Standard' view transform they land in the 8-bit mask PNG as 255 (receiver), 128 (boom) and
# 0 (everything else). Consumers: receiver > 191, boom in 64..191, background < 64.
MASK_RECEIVER = (1.0, 1.0, 1.0, 1.0)
MASK_BOOM = (0.2158605, 0.2158605, 0.2158605, 1.0)  # sRGB 0.5


def link(scene, obj):
    scene.collection.objects.link(obj)
    return obj


def empty(scene, name: str, parent=None):
    obj = bpy.data.objects.new(name, None)
    obj.empty_display_type = "PLAIN_AXES"
    obj.parent = parent
    return link(scene, obj)


def colour_material(name: str, colour, roughness: float = 0.55):
    material = bpy.data.materials.new(name)
    rgba = (*(float(c) for c in colour[:3]), 1.0)
    material.diffuse_color = rgba
    material.roughness = roughness
    material.metallic = 0.0
    tree = compat.ensure_node_tree(material)
    principled = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    principled.inputs["Base Color"].default_value = rgba
    principled.inputs["Roughness"].default_value = roughness
    return material


def image_material(name: str, image, uv_repeat: bool):
    """A matte material showing `image` through the mesh's UVs (both engines)."""
    material = bpy.data.materials.new(name)
    material.diffuse_color = (0.5, 0.5, 0.5, 1.0)
    material.roughness = 1.0
    tree = compat.ensure_node_tree(material)
    principled = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    principled.inputs["Roughness"].default_value = 1.0
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = image
    texture.extension = "REPEAT" if uv_repeat else "EXTEND"
    texture.interpolation = "Linear"
    tree.links.new(texture.outputs["Color"], principled.inputs["Base Color"])
    tree.nodes.active = texture  # Workbench's TEXTURE colour type shows the active image node
    return material


def mesh_from_parts(name: str, parts, materials_by_colour: dict):
    """One mesh holding every part, one material slot per distinct colour."""
    mesh = bpy.data.meshes.new(name)
    vertices, faces, material_index, smooth = [], [], [], []
    slots: list = []
    for part in parts:
        part_vertices, part_faces = part.mesh()
        offset = len(vertices)
        vertices.extend(tuple(map(float, v)) for v in part_vertices)
        faces.extend(tuple(offset + i for i in face) for face in part_faces)
        if part.colour not in materials_by_colour:
            materials_by_colour[part.colour] = colour_material(f"{name}_{part.name}", part.colour)
        material = materials_by_colour[part.colour]
        if material not in slots:
            slots.append(material)
        material_index.extend([slots.index(material)] * len(part_faces))
        smooth.extend(part.smooth_faces())
    mesh.from_pydata(vertices, [], faces)
    for material in slots:
        mesh.materials.append(material)
    mesh.polygons.foreach_set("material_index", material_index)
    compat.shade_smooth(mesh, smooth)
    mesh.validate()
    mesh.update()
    return mesh


def uv_sphere_mesh(name: str, radius: float, segments: int = 64, rings: int = 32):
    """A smooth sphere fine enough that its silhouette is round to well under a pixel."""
    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=radius)
    bm.to_mesh(mesh)
    bm.free()
    compat.shade_smooth(mesh, [True] * len(mesh.polygons))
    return mesh


def ground_mesh(name: str, x_min: float, x_max: float, half_width: float, z: float, uv_span):
    """A rectangle at height z whose UVs run 0..uv_span[0] along X and 0..uv_span[1] along Y."""
    mesh = bpy.data.meshes.new(name)
    corners = [
        (x_min, -half_width, z),
        (x_max, -half_width, z),
        (x_max, half_width, z),
        (x_min, half_width, z),
    ]
    mesh.from_pydata(corners, [], [(0, 1, 2, 3)])
    uv_layer = mesh.uv_layers.new(name="UVMap")
    # The image's u runs along +X (aft), v along +Y (left); above 1 the texture repeats.
    span_u, span_v = uv_span
    uvs = [(0.0, 0.0), (span_u, 0.0), (span_u, span_v), (0.0, span_v)]
    for loop in mesh.loops:
        uv_layer.data[loop.index].uv = uvs[loop.vertex_index]
    mesh.update()
    return mesh

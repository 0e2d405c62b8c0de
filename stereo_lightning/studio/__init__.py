"""The plan side of the data studio: pure Python + numpy (pyarrow for manifests).

Nothing here imports bpy or torch, so it is unit-tested without Blender and imported by
Blender's own Python as well as by the training code.
"""

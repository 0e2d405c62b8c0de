"""The bpy side of the data studio: one scene built per process, then only poses change.

`from blender.scene import StudioScene` imports bpy; this package itself imports without it.
The geometry it builds is pure data in stereo_lightning.studio (aircraft, boom).
"""

from __future__ import annotations

__all__ = ["StudioScene"]


def __getattr__(name):
    # Lazy, so that importing a pure submodule does not drag bpy into the caller's process.
    if name == "StudioScene":
        from blender.scene.studio import StudioScene

        return StudioScene
    raise AttributeError(f"module 'blender.scene' has no attribute {name!r}")

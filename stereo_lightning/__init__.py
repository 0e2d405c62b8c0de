"""Stereo 3D-position regression for automated aerial refueling.

Kept free of heavy imports: `stereo_lightning.studio` (the pure plan side) is imported by
Blender's own Python, which has neither torch nor lightning.
"""

__version__ = "0.1.0"

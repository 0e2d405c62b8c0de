"""The test suite: one folder per package room (studio, blender, data, models, …)."""

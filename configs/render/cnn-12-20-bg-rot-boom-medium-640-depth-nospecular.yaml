# cnn-12-20-bg-rot-boom-medium-640's plan (same seed, rig and poses) with a depth pass and
# Workbench's specular highlight off, for scripts/icp_bias_sources.py (docs/keypoints.md,
# "Where it comes from"): render a shard of it, e.g. --shard 0/125 (40 pairs).
extends: cnn-12-20-bg-rot-boom-medium-640-depth.yaml
name: cnn-12-20-bg-rot-boom-medium-640-depth-nospecular
render: {workbench_specular: false}

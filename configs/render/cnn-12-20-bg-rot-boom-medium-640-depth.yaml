# cnn-12-20-bg-rot-boom-medium-640's plan (same seed, rig and poses) with a depth pass
# for scripts/icp_bias_sources.py (docs/keypoints.md, "Where it comes from"): render a
# shard of it, e.g. --shard 0/125 (40 pairs).
name: cnn-12-20-bg-rot-boom-medium-640-depth
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 70.0, resolution: [640, 360], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 5.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench, depth: true}

# cnn-12-20-bg-rot-boom-medium's test pairs (same seed, rig and poses) with a depth pass, so that
# each landmark a nearer surface covers is marked hidden (keypoints/labels.py): for
# scripts/keypoint_hidden_errors.py (docs/keypoints.md, "Hidden landmarks"); --shard 0/5 is
# about 100 test pairs.
name: cnn-12-20-bg-rot-boom-medium-depth-test
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 70.0, resolution: [320, 180], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 5.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench, depth: true, only_split: test}

# The drifted test render (cnn-12-20-bg-rot-boom-medium-calibration-test.yaml) with Workbench's
# 8-sample anti-aliasing on top of the 2×2 supersampling, beside its clean twin
# (cnn-12-20-bg-rot-boom-medium-aa8-test.yaml): does SGBM + ICP told the true rig still lose
# half its precision when the views alias less? `make rectification-cost` on the two
# (docs/robustness.md "What rectification costs"). A fifth of the pairs is enough:
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-aa8-calibration-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-aa8-calibration-test --shard 0/5
name: cnn-12-20-bg-rot-boom-medium-aa8-calibration-test
seed: 2022
kind: single
count: 5000
camera:
  hfov_deg: 70.0
  resolution: [320, 180]
  baseline_m: 2.0
  right_error:
    per_sequence: {roll_deg: 0.5, pitch_deg: 0.3, yaw_deg: 0.3, baseline_scale: 0.02}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 5.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench, only_split: test, workbench_aa: "8"}

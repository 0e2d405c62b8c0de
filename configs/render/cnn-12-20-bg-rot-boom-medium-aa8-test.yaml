# The reproduction's test poses (cnn-12-20-bg-rot-boom-medium.yaml: same seed, count and splits)
# rendered with Workbench's 8-sample anti-aliasing on top of the 2×2 supersampling: the clean
# twin of cnn-12-20-bg-rot-boom-medium-aa8-calibration-test.yaml.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-aa8-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-aa8-test --shard 0/5
name: cnn-12-20-bg-rot-boom-medium-aa8-test
seed: 2022
kind: single
count: 5000
camera:
  hfov_deg: 70.0
  resolution: [320, 180]
  baseline_m: 2.0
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

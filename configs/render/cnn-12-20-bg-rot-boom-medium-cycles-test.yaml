# Renderer hold-out: the test split of cnn-12-20-bg-rot-boom-medium (the same seed, count and
# splits, so the same 500 poses), rendered with Cycles instead of Workbench. Models trained on
# the Workbench renders are scored on it: the cheapest sim-to-sim gap this machine can measure.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-cycles-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-cycles-test --workers 2
name: cnn-12-20-bg-rot-boom-medium-cycles-test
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
render: {engine: cycles, cycles_samples: 16, only_split: test}

# The 500 test pairs of cnn-12-20-bg-rot-boom-medium (the same seed, count and splits, so the
# same poses and pixels) with the depth pass, so that `make robustness` can sweep haze (its
# attenuation needs each pixel's distance) beside the other six degradations; the timing of
# `make bench` (scripts/bench_robustness.py) runs on it.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-depth-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-depth-test --workers 2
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
render: {engine: workbench, only_split: test, depth: true}

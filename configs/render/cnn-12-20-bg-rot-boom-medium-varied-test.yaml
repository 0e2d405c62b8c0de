# Domain shift, rendered: the 500 test poses of cnn-12-20-bg-rot-boom-medium (the same seed,
# count and splits) over another ground and sky in every pair. Per sequence the ground draws one
# of four procedural tiles (the training set's seed 7 and three unseen ones), slides it by up to
# 2 km, turns it by up to 180° and moves it 300 m up or down, and the sky colour moves by up to
# 0.1 per channel (stereo_lightning/studio/scene_draws.py). Models trained on the fixed ground
# are scored on it by `make robustness … RENDERED=…` (docs/robustness.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-varied-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-varied-test --workers 2
name: cnn-12-20-bg-rot-boom-medium-varied-test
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
  ground:
    enabled: true
    depth_below_m: 1000.0
    texture: procedural
    texture_seed: 7
    per_sequence: {offset_m: 2000.0, rotation_deg: 180.0, depth_below_m: 300.0,
                   texture_seeds: [11, 12, 13]}
  sky_color_per_sequence: 0.1
render: {engine: workbench, only_split: test}

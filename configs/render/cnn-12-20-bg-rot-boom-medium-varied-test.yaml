# Domain shift, rendered: the 500 test poses of cnn-12-20-bg-rot-boom-medium (the same seed,
# count and splits) over another ground and sky in every pair. Per sequence the ground draws one
# of four procedural tiles (the training set's seed 7 and three unseen ones), slides it by up to
# 2 km, turns it by up to 180° and moves it 300 m up or down, and the sky colour moves by up to
# 0.1 per channel (stereo_lightning/studio/scene_draws.py). Models trained on the fixed ground
# are scored on it by `make robustness … RENDERED=…` (docs/robustness.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-varied-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-varied-test --workers 2
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-varied-test
scene: {ground: {per_sequence: {offset_m: 2000.0, rotation_deg: 180.0, depth_below_m: 300.0, texture_seeds: [11, 12, 13]}}, sky_color_per_sequence: 0.1}
render: {only_split: test}

# Other receivers, rendered: the 500 test sequences of cnn-12-20-bg-rot-boom-medium (the same
# seed, count and splits: the same rotations, and the A-10 sequences at the same positions)
# with the A-10-class the models were trained on or a single-engine fighter, per sequence
# (stereo_lightning/studio/receivers.py). The high-wing transport (25 m span) is left out: at
# the fitted rig's 70° it is wholly in view only from about 18 m, so no 12–20 m plan can hold
# it (cnn-12-20-bg-rot-boom-medium-families.yaml has all three at 20–28 m).
# `make robustness … RENDERED=…` scores every model on it, per family (docs/robustness.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-families-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-families-test --workers 2
name: cnn-12-20-bg-rot-boom-medium-families-test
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
  receiver: {model: procedural, families: [a10, fighter]}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench, only_split: test}

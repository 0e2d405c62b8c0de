# Three receiver families in one training set: cnn-12-20-bg-rot-boom-medium's plan (the same
# seed, count and splits: the same rotations, and the A-10 sequences at the same positions) with
# one of three procedural families per sequence: the A-10-class, a single-engine fighter and a
# high-wing transport (stereo_lightning/studio/receivers.py). The key-point model trained on it
# (`make keypoints KEYPOINTS_ARGS="--families"`) is scored per family on its test split, which
# holds the same poses as cnn-12-20-bg-rot-boom-medium-families-test (docs/keypoints.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-families.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-families --workers 2
name: cnn-12-20-bg-rot-boom-medium-families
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
  receiver: {model: procedural, families: [a10, fighter, transport]}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

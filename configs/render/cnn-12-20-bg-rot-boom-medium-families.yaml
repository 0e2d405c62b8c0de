# Three receiver families in one training set: the medium set's rules (seed, count, splits,
# rotation noise, boom, ground) with one of three procedural families per sequence: the
# A-10-class (17.5 m span), a single-engine fighter and a high-wing transport (25.0 m span;
# stereo_lightning/studio/receivers.py). At the fitted rig's 70° the whole transport is in view
# only from about 18 m (25 m of span over 2·tan 35° = 1.4 m of width per metre of range), so
# the range is 20–28 m, an 8-m band like the thesis's 12–20 m: the families are compared with
# each other within this set, not with the 12–20 m set. The key-point model trained on it
# (`make keypoints KEYPOINTS_ARGS="--families"`) is scored per family on its test split
# (docs/keypoints.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-families.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-families --workers 2
name: cnn-12-20-bg-rot-boom-medium-families
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 70.0, resolution: [320, 180], baseline_m: 2.0}
sampling:
  x_range_m: [20.0, 28.0]
  rotation_noise_deg: 5.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural, families: [a10, fighter, transport]}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

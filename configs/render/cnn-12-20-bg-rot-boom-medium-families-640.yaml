# cnn-12-20-bg-rot-boom-medium-families rendered at 640 × 360 (the same seed, rig, poses and
# families): the set `make keypoints KEYPOINTS_ARGS="--families --finish 640x360"` finishes on,
# SGBM + ICP at twice the focal length where ICP's basin at 320 × 180 is narrow (docs/keypoints.md).
name: cnn-12-20-bg-rot-boom-medium-families-640
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 70.0, resolution: [640, 360], baseline_m: 2.0}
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

# cnn-12-20-bg-rot-boom: + rotational noise + the boom.
# Medium variant, the single-pair set of `make reproduce` (SCALE=medium): the thesis's plan rules
# and split fractions at 5,000 pairs, rendered at 320x180, the YOLO-inspired CNN's input size.
# The boom is in because the sequences the CNN is transferred to have it (docs/reproduction.md).
name: cnn-12-20-bg-rot-boom-medium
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
render: {engine: workbench}

# cnn-12-20-bg: receiver 12-20 m over the ground (thesis 3.2.1).
# Small variant: the same plan rules at a size that renders in minutes here.
name: cnn-12-20-bg-small
seed: 2022
kind: single
count: 300
camera: {hfov_deg: 70.0, resolution: [320, 180], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 0.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: false
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

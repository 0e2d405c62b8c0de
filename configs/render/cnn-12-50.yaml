# cnn-12-50: 12-50 m, ground + boom (thesis 4.2.1; its test size 6,299 is a typo: the 4-way fractions
# of chapter III are kept).
name: cnn-12-50
seed: 2022
kind: single
count: 46656
camera: {hfov_deg: 70.0, resolution: [640, 360], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 50.0]
  rotation_noise_deg: 0.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

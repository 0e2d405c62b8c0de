# rnn-12-50: 4-frame sequences (thesis 4.2.2, variant 12-50), ground + boom, no rotation.
# count is in sequences; the manifest holds 4 rows per sequence.
name: rnn-12-50
seed: 2022
kind: sequence
count: 15625
camera: {hfov_deg: 70.0, resolution: [640, 360], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 50.0]
  rotation_noise_deg: 0.0
  trajectory: {variant: "12-50"}
splits: {train: 11952, val: 2110, test: 1563}  # thesis 4.2.2, by sequence
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

# rnn-12-20-medium on the project's first rig: a 90° horizontal field, the guess made before
# the thesis's stated extents were fitted (docs/thesis.md, 'The camera'). The same seed and
# rules as the medium sequence set, so the two differ by the field of view alone: the old
# rig's CNN-LSTM rows of the gap decomposition (make gap).
name: rnn-12-20-medium-hfov90
seed: 2022
kind: sequence
count: 1500
camera: {hfov_deg: 90.0, resolution: [320, 180], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 0.0
  trajectory: {variant: "12-20"}
splits: {train: 11952, val: 2110, test: 1563}  # thesis 4.2.2, by sequence
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

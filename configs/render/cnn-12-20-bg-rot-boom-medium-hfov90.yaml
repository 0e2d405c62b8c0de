# cnn-12-20-bg-rot-boom-medium on the project's first rig: a 90° horizontal field, the guess
# made before the thesis's stated extents were fitted (docs/thesis.md, 'The camera'). The same
# seed and rules as the medium set, so the two differ by the field of view alone: the 'old rig'
# row of the gap decomposition (make gap).
name: cnn-12-20-bg-rot-boom-medium-hfov90
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 90.0, resolution: [320, 180], baseline_m: 2.0}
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

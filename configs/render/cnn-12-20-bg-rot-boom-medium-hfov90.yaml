# cnn-12-20-bg-rot-boom-medium on the project's first rig: a 90° horizontal field, the guess
# made before the thesis's stated extents were fitted (docs/thesis.md, 'The camera'). The same
# seed and rules as the medium set, so the two differ by the field of view alone: the 'old rig'
# row of the gap decomposition (make gap).
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-hfov90
camera: {hfov_deg: 90.0}

# rnn-12-20-medium on the project's first rig: a 90° horizontal field, the guess made before
# the thesis's stated extents were fitted (docs/thesis.md, 'The camera'). The same seed and
# rules as the medium sequence set, so the two differ by the field of view alone: the old
# rig's CNN-LSTM rows of the gap decomposition (make gap).
extends: rnn-12-20-medium.yaml
name: rnn-12-20-medium-hfov90
camera: {hfov_deg: 90.0}

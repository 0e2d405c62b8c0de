# rnn-12-20: 4-frame sequences (thesis 4.2.2, variant 12-20), ground + boom, no rotation.
# count is in sequences; the manifest holds 4 rows per sequence.
# Medium variant, the sequence set of `make reproduce` (SCALE=medium): 1,500 sequences with the
# thesis's 3-way split fractions, rendered at 320x180.
extends: rnn-12-20.yaml
name: rnn-12-20-medium
count: 1500
camera: {resolution: [320, 180]}

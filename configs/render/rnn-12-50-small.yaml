# rnn-12-50: 4-frame sequences (thesis 4.2.2, variant 12-50), ground + boom, no rotation.
# count is in sequences; the manifest holds 4 rows per sequence.
# Small variant: the same plan rules at a size that renders in minutes here.
extends: rnn-12-50.yaml
name: rnn-12-50-small
count: 60
camera: {resolution: [320, 180]}

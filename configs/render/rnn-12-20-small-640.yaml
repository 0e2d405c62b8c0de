# rnn-12-20-small's trajectories (same seed and sample ids) rendered at 640x360.
extends: rnn-12-20-small.yaml
name: rnn-12-20-small-640
camera: {resolution: [640, 360]}

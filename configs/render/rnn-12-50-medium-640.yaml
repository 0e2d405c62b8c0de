# rnn-12-50-medium's trajectories (same seed, rig and sample ids) rendered at 640x360: the
# finish's frames for the tracked hybrid at 12-50 m.
extends: rnn-12-50-medium.yaml
name: rnn-12-50-medium-640
camera: {resolution: [640, 360]}

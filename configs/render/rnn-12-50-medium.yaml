# rnn-12-50 at the medium set's size: 1,500 four-frame sequences of the thesis's 12-50 m
# trajectories (ground and boom) on the fitted rig at 320x180, the sequences the 12-50 m key
# points and their tracker are scored on (make keypoints KEYPOINTS_ARGS="--range 12-50 --sequences").
extends: rnn-12-50.yaml
name: rnn-12-50-medium
count: 1500
camera: {resolution: [320, 180]}

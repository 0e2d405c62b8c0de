# cnn-12-20-bg-rot-boom-medium-families rendered at 640 × 360 (the same seed, rig, poses and
# families): the set `make keypoints KEYPOINTS_ARGS="--families --finish 640x360"` finishes on,
# SGBM + ICP at twice the focal length where ICP's basin at 320 × 180 is narrow (docs/keypoints.md).
extends: cnn-12-20-bg-rot-boom-medium-families.yaml
name: cnn-12-20-bg-rot-boom-medium-families-640
camera: {resolution: [640, 360]}

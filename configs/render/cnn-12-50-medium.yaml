# cnn-12-50 at the medium set's size: the thesis's 12-50 m pair rules (ground and boom, no
# rotation noise) on the fitted rig, 5,000 pairs at 320x180: the key points and the hybrid over
# the whole approach (make keypoints KEYPOINTS_ARGS="--range 12-50").
extends: cnn-12-50.yaml
name: cnn-12-50-medium
count: 5000
camera: {resolution: [320, 180]}

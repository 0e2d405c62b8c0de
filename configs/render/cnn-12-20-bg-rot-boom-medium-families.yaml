# Three receiver families in one training set: the medium set's rules (seed, count, splits,
# rotation noise, boom, ground) with one of three procedural families per sequence: the
# A-10-class (17.5 m span), a single-engine fighter and a high-wing transport (25.0 m span;
# stereo_lightning/studio/receivers.py). At the fitted rig's 70° the whole transport is in view
# only from about 18 m (25 m of span over 2·tan 35° = 1.4 m of width per metre of range), so
# the range is 20–28 m, an 8-m band like the thesis's 12–20 m: the families are compared with
# each other within this set, not with the 12–20 m set. The key-point model trained on it
# (`make keypoints KEYPOINTS_ARGS="--families"`) is scored per family on its test split
# (docs/keypoints.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-families.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-families --workers 2
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-families
sampling: {x_range_m: [20.0, 28.0]}
scene: {receiver: {families: [a10, fighter, transport]}}

# Other receivers, rendered: the 500 test sequences of cnn-12-20-bg-rot-boom-medium (the same
# seed, count and splits: the same rotations, and the A-10 sequences at the same positions)
# with the A-10-class the models were trained on or a single-engine fighter, per sequence
# (stereo_lightning/studio/receivers.py). The high-wing transport (25 m span) is left out: at
# the fitted rig's 70° it is wholly in view only from about 18 m, so no 12–20 m plan can hold
# it (cnn-12-20-bg-rot-boom-medium-families.yaml has all three at 20–28 m).
# `make robustness … RENDERED=…` scores every model on it, per family (docs/robustness.md).
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-families-test.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-families-test --workers 2
extends: cnn-12-20-bg-rot-boom-medium-families.yaml
name: cnn-12-20-bg-rot-boom-medium-families-test
sampling: {x_range_m: [12.0, 20.0]}
scene: {receiver: {families: [a10, fighter]}}
render: {only_split: test}

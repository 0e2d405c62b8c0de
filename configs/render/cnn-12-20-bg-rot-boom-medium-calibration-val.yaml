# The drifted rig of cnn-12-20-bg-rot-boom-medium-calibration-test.yaml on the medium set's 500
# validation poses: what a remedy for the drift is chosen on, before the test render scores it.
# python blender/render_sequences.py --config configs/render/cnn-12-20-bg-rot-boom-medium-calibration-val.yaml \
#   --out datasets/cnn-12-20-bg-rot-boom-medium-calibration-val --workers 2
extends: cnn-12-20-bg-rot-boom-medium-calibration-test.yaml
name: cnn-12-20-bg-rot-boom-medium-calibration-val
render: {only_split: val}

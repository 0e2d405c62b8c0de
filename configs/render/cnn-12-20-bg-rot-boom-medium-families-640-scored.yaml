# The three-family set's validation and test poses at 640x360: its finish's calibration and
# test pairs, without rendering the training pairs again.
extends: cnn-12-20-bg-rot-boom-medium-families-640.yaml
name: cnn-12-20-bg-rot-boom-medium-families-640-scored
render: {only_splits: [val, test]}

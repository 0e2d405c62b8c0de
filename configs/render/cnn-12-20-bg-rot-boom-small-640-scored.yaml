# cnn-12-20-bg-rot-boom-small's validation and test poses at 640x360: make reproduce
# SCALE=small's finish (the medium scale's is cnn-12-20-bg-rot-boom-medium-640-scored).
extends: cnn-12-20-bg-rot-boom-small-640.yaml
name: cnn-12-20-bg-rot-boom-small-640-scored
render: {only_splits: [val, test]}

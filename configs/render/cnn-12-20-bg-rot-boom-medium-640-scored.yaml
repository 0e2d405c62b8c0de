# The medium set's validation and test poses (same seed, plan and sample ids) at 640x360: what
# the key points' SGBM + ICP finish is calibrated on (validation) and scored on (test). The
# network still sees the 320x180 set; the training pairs are not rendered again.
extends: cnn-12-20-bg-rot-boom-medium-640.yaml
name: cnn-12-20-bg-rot-boom-medium-640-scored
render: {only_splits: [val, test]}

# cnn-12-50-medium's validation and test poses at 640x360: the finish's calibration and test
# pairs at 12-50 m, without rendering the training pairs again.
extends: cnn-12-50-medium-640.yaml
name: cnn-12-50-medium-640-scored
render: {only_splits: [val, test]}

# rnn-12-50-medium's validation and test sequences at 640x360: where the tracked hybrid's SGBM +
# ICP finish runs and is calibrated (validation) and scored (test), without the training
# sequences.
extends: rnn-12-50-medium-640.yaml
name: rnn-12-50-medium-640-scored
render: {only_splits: [val, test]}

# rnn-12-20-medium's validation and test sequences at 640x360: the tracked estimator's frames
# at the 640 finish (scripts/profile_hybrid.py), without rendering the training sequences.
extends: rnn-12-20-medium-640.yaml
name: rnn-12-20-medium-640-scored
render: {only_splits: [val, test]}

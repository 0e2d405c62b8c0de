# rnn-12-20-small's validation and test sequences at 640x360: make reproduce SCALE=small's
# tracked finish (the medium scale's is rnn-12-20-medium-640-scored).
extends: rnn-12-20-small-640.yaml
name: rnn-12-20-small-640-scored
render: {only_splits: [val, test]}

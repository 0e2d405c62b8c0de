# cnn-12-20-bg-rot-boom-medium's test pairs (same seed, rig and poses) with a depth pass, so that
# each landmark a nearer surface covers is marked hidden (keypoints/labels.py): for
# scripts/keypoint_hidden_errors.py (docs/keypoints.md, "Hidden landmarks"); --shard 0/5 is
# about 100 test pairs.
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-depth-test
render: {depth: true, only_split: test}

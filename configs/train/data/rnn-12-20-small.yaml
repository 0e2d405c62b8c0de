# A few sequences of rnn-12-20's rules: `make demo` and `make reproduce SCALE=small` (minutes on
# 2 cores; numbers mean little).
# Rendered by `make render DATASET=rnn-12-20-small` (configs/render/rnn-12-20-small.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/rnn-12-20-small.yaml
data:
  init_args:
    root: datasets/rnn-12-20-small

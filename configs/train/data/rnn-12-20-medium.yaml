# rnn-12-20's rules with the boom at the reproduction's size: the sequences of `make reproduce`
# (SCALE=medium). Thesis (transfer-train): validation 1.61 cm, test 1.43 cm.
# Rendered by `make render DATASET=rnn-12-20-medium` (configs/render/rnn-12-20-medium.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/rnn-12-20-medium.yaml
data:
  init_args:
    root: datasets/rnn-12-20-medium

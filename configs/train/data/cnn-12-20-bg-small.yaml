# 300 pairs of cnn-12-20-bg's rules: CPU smoke runs (a few minutes on 2 cores; numbers mean little).
# Rendered by `make render DATASET=cnn-12-20-bg-small` (configs/render/cnn-12-20-bg-small.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg-small.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg-small

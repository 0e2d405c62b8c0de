# 300 pairs of cnn-12-20-bg-rot-boom's rules: `make demo` and `make reproduce SCALE=small`.
# Rendered by `make render DATASET=cnn-12-20-bg-rot-boom-small` (configs/render/cnn-12-20-bg-rot-boom-small.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg-rot-boom-small.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom-small

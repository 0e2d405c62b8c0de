# Pairs at 12–50 m over the ground with the boom. docs/thesis.md §7, table 7 (validation): medium
# 34.15 cm; medium test 32.54 cm (table 10).
# Rendered by `make render DATASET=cnn-12-50` (configs/render/cnn-12-50.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-50.yaml
data:
  init_args:
    root: datasets/cnn-12-50

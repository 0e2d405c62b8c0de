# Sequences ending at 12–50 m. docs/thesis.md §7, table 8 (validation): transfer-train 6.19,
# transfer-static 24.78, full-train 11.17 cm; transfer-train test 6.69 cm.
# Rendered by `make render DATASET=rnn-12-50` (configs/render/rnn-12-50.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/rnn-12-50.yaml
data:
  init_args:
    root: datasets/rnn-12-50

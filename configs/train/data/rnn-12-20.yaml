# Sequences ending at 12–20 m (thesis 4.2.2). docs/thesis.md §7, table 9 (validation):
# transfer-train 1.61, transfer-static 55.33, full-train 3.17 cm; transfer-train test 1.43 cm.
# Rendered by `make render DATASET=rnn-12-20` (configs/render/rnn-12-20.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/rnn-12-20.yaml
data:
  init_args:
    root: datasets/rnn-12-20

# Pairs at 12–20 m over the ground (thesis 4.2.1). docs/thesis.md §7, table 4 (validation), offline: small 6.87, medium 5.64,
# large 5.10, yolo 3.50 cm; yolo test 3.56 cm.
# Rendered by `make render DATASET=cnn-12-20-bg` (configs/render/cnn-12-20-bg.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg

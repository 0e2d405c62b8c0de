# Pairs at 12–20 m over the ground with rotation noise and the boom. docs/thesis.md §7, table 4 (validation): small 14.93,
# medium 10.53, large 10.21, yolo 8.39 cm; yolo test 8.36 cm.
# Rendered by `make render DATASET=cnn-12-20-bg-rot-boom` (configs/render/cnn-12-20-bg-rot-boom.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg-rot-boom.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom

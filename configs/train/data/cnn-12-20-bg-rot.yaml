# Pairs at 12–20 m over the ground with rotation noise. docs/thesis.md §7, table 4 (validation): small 14.30, medium 11.68,
# large 9.47, yolo 6.16 cm; yolo test 6.28 cm.
# Rendered by `make render DATASET=cnn-12-20-bg-rot` (configs/render/cnn-12-20-bg-rot.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg-rot.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg-rot

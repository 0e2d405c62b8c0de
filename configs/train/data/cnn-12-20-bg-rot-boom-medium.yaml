# 5,000 pairs of cnn-12-20-bg-rot-boom's rules: the pairs of `make reproduce` (SCALE=medium) and
# of `make keypoints`. Thesis, on its 30,338 training pairs: validation 8.39 cm, test 8.36 cm (yolo).
# Rendered by `make render DATASET=cnn-12-20-bg-rot-boom-medium` (configs/render/cnn-12-20-bg-rot-boom-medium.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg-rot-boom-medium.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom-medium

# cnn-12-20-bg-rot-boom-medium's rules with three receiver families mixed (A-10-class, fighter,
# transport) at 20–28 m (the transport's 25 m span needs the range): `make keypoints --families`.
# Rendered by `make render DATASET=cnn-12-20-bg-rot-boom-medium-families` (configs/render/cnn-12-20-bg-rot-boom-medium-families.yaml). Compose with a recipe:
# python -m stereo_lightning fit --config configs/train/model/<recipe>.yaml --config configs/train/data/cnn-12-20-bg-rot-boom-medium-families.yaml
data:
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom-medium-families

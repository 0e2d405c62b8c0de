# cnn-12-20-bg-rot-boom: + rotational noise + the boom.
# Medium variant, the single-pair set of `make reproduce` (SCALE=medium): the thesis's plan rules
# and split fractions at 5,000 pairs, rendered at 320x180, the YOLO-inspired CNN's input size.
# The boom is in because the sequences the CNN is transferred to have it (docs/reproduction.md).
extends: cnn-12-20-bg-rot-boom.yaml
name: cnn-12-20-bg-rot-boom-medium
count: 5000
camera: {resolution: [320, 180]}

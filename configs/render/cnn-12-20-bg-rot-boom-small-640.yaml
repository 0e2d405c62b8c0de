# cnn-12-20-bg-rot-boom-small's poses rendered at 640x360: the finish of make reproduce
# SCALE=small's hybrid (the medium scale's is cnn-12-20-bg-rot-boom-medium-640).
extends: cnn-12-20-bg-rot-boom-small.yaml
name: cnn-12-20-bg-rot-boom-small-640
camera: {resolution: [640, 360]}

# cnn-12-50-medium's poses (same seed, plan and sample ids) rendered at 640x360: the finish's
# and the 640x360 network's images, where a receiver at 50 m spans about 160 px.
extends: cnn-12-50-medium.yaml
name: cnn-12-50-medium-640
camera: {resolution: [640, 360]}

# cnn-12-20-bg-rot-boom: + rotational noise + the boom.
# Small variant: the same plan rules at a size that renders in minutes here.
extends: cnn-12-20-bg-rot-boom.yaml
name: cnn-12-20-bg-rot-boom-small
count: 300
camera: {resolution: [320, 180]}

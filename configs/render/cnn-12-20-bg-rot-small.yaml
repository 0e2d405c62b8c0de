# cnn-12-20-bg-rot: + rotational noise U[-5, 5] deg per axis.
# Small variant: the same plan rules at a size that renders in minutes here.
extends: cnn-12-20-bg-rot.yaml
name: cnn-12-20-bg-rot-small
count: 300
camera: {resolution: [320, 180]}

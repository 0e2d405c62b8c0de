# The sphere set (configs/render/sphere.yaml) at 320x180, for the demo and quick runs.
extends: sphere.yaml
name: sphere-small
camera: {resolution: [320, 180]}

# cnn-12-20-bg: receiver 12-20 m over the ground (thesis 3.2.1).
# Small variant: the same plan rules at a size that renders in minutes here.
extends: cnn-12-20-bg.yaml
name: cnn-12-20-bg-small
count: 300
camera: {resolution: [320, 180]}

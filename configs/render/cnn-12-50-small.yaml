# cnn-12-50: 12-50 m, ground + boom (thesis 4.2.1; its test size 6,299 is a typo: the 4-way fractions
# of chapter III are kept).
# Small variant: the same plan rules at a size that renders in minutes here.
extends: cnn-12-50.yaml
name: cnn-12-50-small
count: 300
camera: {resolution: [320, 180]}

# cnn-12-20-bg-rot: + rotational noise U[-5, 5] deg per axis.
extends: cnn-12-20-bg.yaml
name: cnn-12-20-bg-rot
sampling: {rotation_noise_deg: 5.0}

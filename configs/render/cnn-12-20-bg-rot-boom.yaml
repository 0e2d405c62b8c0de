# cnn-12-20-bg-rot-boom: + rotational noise + the boom.
extends: cnn-12-20-bg-rot.yaml
name: cnn-12-20-bg-rot-boom
scene: {boom: true}

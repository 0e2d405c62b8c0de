# cnn-12-20-bg-rot-boom-medium as the thesis made its images: rendered at 640x360 and scaled
# down to the network's 320x180 when the training cache is built (|L-R| first, then
# cv2.INTER_AREA, a 2x2 box average; stereo_lightning/models/preprocessing.py). The same seed, rig and
# poses as the native 320x180 set: the 'downscaled render' row of make gap.
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-640
camera: {resolution: [640, 360]}

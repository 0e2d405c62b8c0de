# rnn-12-20-medium as the thesis made its images: rendered at 640x360 and scaled down to the
# network's 320x180 when the training cache is built (|L-R| first, then cv2.INTER_AREA, a 2x2
# box average; stereo_lightning/models/preprocessing.py). The same seed, rig and trajectories
# as the native 320x180 set: the downscaled render's CNN-LSTM rows of make gap.
extends: rnn-12-20-medium.yaml
name: rnn-12-20-medium-640
camera: {resolution: [640, 360]}

# rnn-12-20-medium as the thesis made its images: rendered at 640x360 and scaled down to the
# network's 320x180 when the training cache is built (|L-R| first, then cv2.INTER_AREA, a 2x2
# box average; stereo_lightning/models/preprocessing.py). The same seed, rig and trajectories
# as the native 320x180 set: the downscaled render's CNN-LSTM rows of make gap.
name: rnn-12-20-medium-640
seed: 2022
kind: sequence
count: 1500
camera: {hfov_deg: 70.0, resolution: [640, 360], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 0.0
  trajectory: {variant: "12-20"}
splits: {train: 11952, val: 2110, test: 1563}  # thesis 4.2.2, by sequence
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

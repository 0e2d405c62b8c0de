# cnn-12-20-bg-rot-boom-medium as the thesis made its images: rendered at 640x360 and scaled
# down to the network's 320x180 when the training cache is built (|L-R| first, then
# cv2.INTER_AREA, a 2x2 box average; stereo_lightning/models/preprocessing.py). The same seed, rig and
# poses as the native 320x180 set: the 'downscaled render' row of make gap.
name: cnn-12-20-bg-rot-boom-medium-640
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 70.0, resolution: [640, 360], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 5.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: workbench}

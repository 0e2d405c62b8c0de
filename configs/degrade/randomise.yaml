# Domain randomisation for training (data.init_args.train_degradations): what a boom camera may
# add, each drawn per training sample and applied with the probability given (about one
# sample in eight stays clean). Ranges span mild to the sweeps' middle levels
# (configs/robustness/sweeps.yaml), leaving the severe ones for testing.
# python -m stereo_lightning fit --config configs/train/model/yolo.yaml --data.init_args.root datasets/cnn-12-20-bg-rot-boom-medium \
#   --data.init_args.train_degradations configs/degrade/randomise.yaml
degradations:
  - {kind: exposure, gain: [0.15, 1.0], probability: 0.4}
  - {kind: motion_blur, length_px: [1, 8], angle_deg: [0, 180], probability: 0.3}
  - {kind: sensor_noise, full_well_e: 10000, read_sigma_dn: [1, 12], probability: 0.5}
  - {kind: jpeg, quality: [30, 95], probability: 0.4}

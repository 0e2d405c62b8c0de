# Cycles in training: the quarter of cnn-12-20-bg-rot-boom-medium's train split that a
# train_fraction of 0.25 trains on (the same seed, count and splits, so the same poses, labels
# and rig), rendered with Cycles as the renderer hold-out (-cycles-test) is. A fit takes each
# training pair's image from either render at random (the DataModules' train_alternate):
# make keypoints KEYPOINTS_ARGS="--train-alternate cycles" renders it and trains so.
name: cnn-12-20-bg-rot-boom-medium-cycles-train0.25
seed: 2022
kind: single
count: 5000
camera: {hfov_deg: 70.0, resolution: [320, 180], baseline_m: 2.0}
sampling:
  x_range_m: [12.0, 20.0]
  rotation_noise_deg: 5.0
splits: {train: 30338, val: 5353, val_offline: 6299, test: 4666}  # thesis 3.2.1
scene:
  subject: receiver
  receiver: {model: procedural}
  boom: true
  ground: {enabled: true, depth_below_m: 1000.0, texture: procedural, texture_seed: 7}
render: {engine: cycles, cycles_samples: 16, only_split: train, only_fraction: 0.25}

# Cycles in training: the quarter of cnn-12-20-bg-rot-boom-medium's train split that a
# train_fraction of 0.25 trains on (the same seed, count and splits, so the same poses, labels
# and rig), rendered with Cycles as the renderer hold-out (-cycles-test) is. A fit takes each
# training pair's image from either render at random (the DataModules' train_alternate):
# make keypoints KEYPOINTS_ARGS="--train-alternate cycles" renders it and trains so.
extends: cnn-12-20-bg-rot-boom-medium.yaml
name: cnn-12-20-bg-rot-boom-medium-cycles-train0.25
render: {engine: cycles, cycles_samples: 16, only_split: train, only_fraction: 0.25}

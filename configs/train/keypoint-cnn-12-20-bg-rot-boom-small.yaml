# The stereo key-point model (beyond the thesis; docs/keypoints.md) on the small pairs (make demo):
# 13 A-10 landmarks as heat maps on each image, triangulated through the dataset's rig and
# fitted to the A-10's template. val_rmse is the whole estimator's position error (m).
# python -m stereo_lightning fit --config configs/train/keypoint-cnn-12-20-bg-rot-boom-small.yaml
model:
  class_path: stereo_lightning.tasks.KeypointTask
  init_args:
    input_size: [320, 180]  # (W, H) of each image; the pair is resized to it
    family: a10
    width: 16
    lr: 0.001
data:
  class_path: stereo_lightning.data.keypoint_data.KeypointPairDataModule
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom-small
    dataset_name: cnn-12-20-bg-rot-boom-small
    batch_size: 8
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: keypoint-cnn-12-20-bg-rot-boom-small}
early_stopping:
  patience_epochs: 20

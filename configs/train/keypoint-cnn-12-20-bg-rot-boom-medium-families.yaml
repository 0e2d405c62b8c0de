# The stereo key-point model (docs/keypoints.md) on a set that mixes three receiver families:
# one network for the A-10-class, the fighter and the transport (heat map k is landmark k of
# the family each pair shows; 13 maps, the A-10's count), each pair fitted to its own family's
# template. val_rmse is the whole estimator's position error (m).
# python -m stereo_lightning fit --config configs/train/keypoint-cnn-12-20-bg-rot-boom-medium-families.yaml
model:
  class_path: stereo_lightning.tasks.KeypointTask
  init_args:
    input_size: [320, 180]  # (W, H) of each image; the pair is resized to it
    family: [a10, fighter, transport]
    width: 16
    lr: 0.001
data:
  class_path: stereo_lightning.data.keypoint_data.KeypointPairDataModule
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom-medium-families
    dataset_name: cnn-12-20-bg-rot-boom-medium-families
    batch_size: 16
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: keypoint-cnn-12-20-bg-rot-boom-medium-families}
early_stopping:
  patience_epochs: 20

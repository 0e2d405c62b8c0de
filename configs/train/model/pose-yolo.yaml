# Beyond the thesis: position, attitude and a per-axis σ from the YOLO-inspired CNN (docs/pose.md).
# The CNN is the thesis's, unchanged; a 6-D rotation head (the attitude relative to the line of
# sight, turned into the world attitude with the predicted position) and a log-σ head read its
# last hidden layer (stereo_lightning/models/pose.py).
# The pose model of `make reproduce` (SCALE=medium), on pairs with rotation noise.
# Compose with a pair dataset: python -m stereo_lightning fit --config configs/train/model/pose-yolo.yaml --data.init_args.root datasets/<dataset>
# (the run is named pose-yolo-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.PoseRegressionTask
  init_args:
    arch: yolo
    input_size: [320, 180]  # (W, H); fixed by the architecture; the data are resized to it
    lr: 0.001
    attitude: true
    uncertainty: true
    attitude_weight: 20.0  # the rotation term's spread is ~0.01 against the position's ~0.1-1
    allocentric: true  # the attitude relative to the line of sight: what the pixels show
data:
  class_path: stereo_lightning.data.datamodules.StereoPairDataModule
  init_args:
    batch_size: 32
    num_workers: 0
    mirror: true  # the reproduction's better recipe; it maps the attitude too (roll → −roll, yaw → −yaw)
trainer:
  max_epochs: 40
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 10

# The YOLO-inspired CNN for CPU runs on a few hundred pairs (make demo, make reproduce SCALE=small):
# batch 16 for more steps from few pairs, at most 10 epochs; the numbers it reaches mean little.
# Compose with a dataset: python -m stereo_lightning fit --config configs/train/model/yolo-quick.yaml --data.init_args.root datasets/<dataset>
# (the run is named yolo-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.PositionRegressionTask
  init_args:
    arch: yolo
    input_size: [320, 180]  # (W, H); fixed by the architecture; the data are resized to it
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoPairDataModule
  init_args:
    batch_size: 16  # per device
    num_workers: 0
    # online validation on val; `validate --data.init_args.val_split val_offline` for the thesis's tables
trainer:
  max_epochs: 10
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

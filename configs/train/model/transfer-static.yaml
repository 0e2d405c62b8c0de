# The thesis's CNN-LSTM, transfer-static: the trained YOLO-inspired CNN frozen, only the LSTMs and
# the head learn (docs/thesis.md §7, tables 8 and 9).
# Compose with a sequence dataset: python -m stereo_lightning fit --config configs/train/model/transfer-static.yaml --data.init_args.root datasets/<dataset> --model.init_args.cnn_checkpoint PATH
# (the run is named transfer-static-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo
    variant: transfer-static
    cnn_checkpoint: null  # REQUIRED: the best yolo CNN checkpoint, e.g. runs/yolo-cnn-12-20-bg/version_0/checkpoints/best_….ckpt
    input_size: [320, 180]  # (W, H) of each frame
    frames: 4
    hidden: 2048  # LSTM units per axis
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoSequenceDataModule
  init_args:
    frames: 4
    batch_size: 16  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

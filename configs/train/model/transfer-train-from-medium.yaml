# The thesis's CNN-LSTM, transfer-train, from its Medium CNN: the 12–50 m setting (docs/thesis.md §7, tables 8 and 9:
# 6.69 cm on rnn-12-50's test split; the CNN of cnn-12-50, ground and boom).
# Compose with a sequence dataset: python -m stereo_lightning fit --config configs/train/model/transfer-train-from-medium.yaml --data.init_args.root datasets/<dataset> --model.init_args.cnn_checkpoint PATH
# (the run is named transfer-train-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: medium
    variant: transfer-train
    cnn_checkpoint: null  # REQUIRED: the best medium CNN checkpoint, e.g. runs/medium-cnn-12-50/version_0/checkpoints/best_….ckpt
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

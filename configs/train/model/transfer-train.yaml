# The thesis's CNN-LSTM, transfer-train: the YOLO-inspired CNN trained on pairs, then trained on with
# an LSTM per axis over 4 frames (docs/thesis.md §7, tables 8 and 9: its best, 1.43 cm on rnn-12-20's test split;
# the thesis's 12–20 m CNN-LSTMs start from the yolo CNN of cnn-12-20-bg).
# Compose with a sequence dataset: python -m stereo_lightning fit --config configs/train/model/transfer-train.yaml --data.init_args.root datasets/<dataset> --model.init_args.cnn_checkpoint PATH
# (the run is named transfer-train-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo
    variant: transfer-train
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

# CNN-LSTM full-train on rnn-12-50 (docs/thesis.md §7: validation thesis table 8: transfer-train 6.19, transfer-static 24.78, full-train 11.17 cm; transfer-train test 6.69 cm).
# Transfer variants start from the best medium CNN trained on cnn-12-50 (ground + boom).
# python -m stereo_lightning fit --config configs/train/full-train-rnn-12-50.yaml
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo_strided
    variant: full-train
    cnn_checkpoint: null  # full-train starts from random CNN weights
    input_size: [320, 180]  # (W, H) of each frame
    frames: 4
    hidden: 2048  # LSTM units per axis
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoSequenceDataModule
  init_args:
    root: datasets/rnn-12-50
    dataset_name: rnn-12-50
    frames: 4
    batch_size: 16  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: full-train-rnn-12-50}
early_stopping:
  patience_epochs: 20

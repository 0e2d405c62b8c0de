# CNN-LSTM full-train on rnn-12-20 (docs/thesis.md §7: validation thesis table 9: transfer-train 1.61, transfer-static 55.33, full-train 3.17 cm; transfer-train test 1.43 cm).
# Transfer variants start from the best yolo CNN trained on cnn-12-20-bg (ground only, thesis 4.2.1).
# python -m stereo_lightning fit --config configs/train/full-train-rnn-12-20.yaml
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
    root: datasets/rnn-12-20
    dataset_name: rnn-12-20
    frames: 4
    batch_size: 16  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: full-train-rnn-12-20}
early_stopping:
  patience_epochs: 20

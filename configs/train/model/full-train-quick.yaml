# The full-train CNN-LSTM for a CPU smoke run on a small render: minutes on 2 cores; numbers mean little.
# Compose with a sequence dataset: python -m stereo_lightning fit --config configs/train/model/full-train-quick.yaml --data.init_args.root datasets/<dataset>
# (the run is named full-train-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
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
    frames: 4
    batch_size: 8  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 5
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

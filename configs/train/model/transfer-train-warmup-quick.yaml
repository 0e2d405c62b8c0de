# The CNN-LSTM of `make demo` and `make reproduce SCALE=small`: transfer-train with the frozen
# warm-up of transfer-train-warmup, batch 4 for more steps from few sequences, at most 8 epochs;
# minutes on 2 cores, numbers mean little.
# Compose with a sequence dataset: python -m stereo_lightning fit --config configs/train/model/transfer-train-warmup-quick.yaml --data.init_args.root datasets/<dataset> --model.init_args.cnn_checkpoint PATH
# (the run is named transfer-train-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo
    variant: transfer-train
    cnn_checkpoint: null  # REQUIRED: a yolo CNN checkpoint of the small pairs (make demo passes it)
    input_size: [320, 180]  # (W, H) of each frame
    frames: 4
    hidden: 2048  # LSTM units per axis
    lr: 0.001
    cnn_lr_factor: 0.1  # the transferred CNN learns 10x slower than the random head (see the task)
    cnn_warmup_epochs: 4  # and stays frozen while the head learns to use it
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoSequenceDataModule
  init_args:
    frames: 4
    batch_size: 4  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 8
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

# CNN-LSTM transfer-train on rnn-12-20-small (docs/thesis.md §7: validation thesis table 9: transfer-train 1.61, transfer-static 55.33, full-train 3.17 cm; transfer-train test 1.43 cm).
# CPU smoke run on the small render: minutes on 2 cores; numbers mean little.
# Transfer variants start from the best yolo CNN trained on cnn-12-20-bg (ground only, thesis 4.2.1).
# python -m stereo_lightning fit --config configs/train/transfer-train-rnn-12-20-small.yaml --model.init_args.cnn_checkpoint PATH
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo
    variant: transfer-train
    cnn_checkpoint: null  # REQUIRED: a yolo CNN checkpoint trained on cnn-12-20-bg-rot-boom-small (make demo passes it)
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
    root: datasets/rnn-12-20-small
    dataset_name: rnn-12-20-small
    frames: 4
    batch_size: 4  # sequences per device; more steps from few sequences
    num_workers: 0
trainer:
  max_epochs: 8
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: transfer-train-rnn-12-20-small}
early_stopping:
  patience_epochs: 20

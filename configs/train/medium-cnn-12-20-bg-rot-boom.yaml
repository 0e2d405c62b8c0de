# Medium CNN on cnn-12-20-bg-rot-boom (docs/thesis.md §7: validation thesis table 4: small 14.93, medium 10.53, large 10.21, yolo 8.39 cm; yolo test 8.36 cm).
# python -m stereo_lightning fit --config configs/train/medium-cnn-12-20-bg-rot-boom.yaml
model:
  class_path: stereo_lightning.tasks.PositionRegressionTask
  init_args:
    arch: medium
    input_size: [320, 180]  # (W, H); fixed by the architecture; the data are resized to it
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoPairDataModule
  init_args:
    root: datasets/cnn-12-20-bg-rot-boom
    dataset_name: cnn-12-20-bg-rot-boom
    batch_size: 32  # per device
    num_workers: 0
    val_split: val  # online validation; `validate --data.init_args.val_split val_offline` for the tables
    test_split: test
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: medium-cnn-12-20-bg-rot-boom}
early_stopping:
  patience_epochs: 20

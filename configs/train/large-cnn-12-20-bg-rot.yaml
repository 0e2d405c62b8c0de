# Large CNN on cnn-12-20-bg-rot (docs/thesis.md §7: validation thesis table 4: small 14.30, medium 11.68, large 9.47, yolo 6.16 cm; yolo test 6.28 cm).
# python -m stereo_lightning fit --config configs/train/large-cnn-12-20-bg-rot.yaml
model:
  class_path: stereo_lightning.tasks.PositionRegressionTask
  init_args:
    arch: large
    input_size: [320, 180]  # (W, H); fixed by the architecture; the data are resized to it
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoPairDataModule
  init_args:
    root: datasets/cnn-12-20-bg-rot
    dataset_name: cnn-12-20-bg-rot
    batch_size: 32  # per device
    num_workers: 0
    val_split: val  # online validation; `validate --data.init_args.val_split val_offline` for the tables
    test_split: test
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: large-cnn-12-20-bg-rot}
early_stopping:
  patience_epochs: 20

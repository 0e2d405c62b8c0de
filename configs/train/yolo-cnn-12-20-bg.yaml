# YOLO-inspired CNN on cnn-12-20-bg (docs/thesis.md §7: validation (offline) thesis table 4: small 6.87, medium 5.64, large 5.10, yolo 3.50 cm; yolo test 3.56 cm).
# python -m stereo_lightning fit --config configs/train/yolo-cnn-12-20-bg.yaml
model:
  class_path: stereo_lightning.tasks.PositionRegressionTask
  init_args:
    arch: yolo
    input_size: [320, 180]  # (W, H); fixed by the architecture; the data are resized to it
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoPairDataModule
  init_args:
    root: datasets/cnn-12-20-bg
    dataset_name: cnn-12-20-bg
    batch_size: 32  # per device
    num_workers: 0
    val_split: val  # online validation; `validate --data.init_args.val_split val_offline` for the tables
    test_split: test
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: yolo-cnn-12-20-bg}
early_stopping:
  patience_epochs: 20

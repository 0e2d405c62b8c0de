# Medium CNN on cnn-12-50 (docs/thesis.md §7: thesis table 7 (validation): medium 34.15 cm; medium test 32.54 cm (table 10)).
# python -m stereo_lightning fit --config configs/train/medium-cnn-12-50.yaml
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
    root: datasets/cnn-12-50
    dataset_name: cnn-12-50
    batch_size: 32  # per device
    num_workers: 0
    val_split: val  # online validation; `validate --data.init_args.val_split val_offline` for the tables
    test_split: test
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: medium-cnn-12-50}
early_stopping:
  patience_epochs: 20

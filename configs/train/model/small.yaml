# The thesis's Small CNN (docs/thesis.md §7, table 4), the one network fed 640×360.
# The thesis's recipe (Adam 1e-3, batch 32, early stopping after 20 epochs without a better val_rmse).
# Compose with a dataset: python -m stereo_lightning fit --config configs/train/model/small.yaml --data.init_args.root datasets/<dataset>
# (the run is named small-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.PositionRegressionTask
  init_args:
    arch: small
    input_size: [640, 360]  # (W, H); fixed by the architecture; the data are resized to it
    lr: 0.001
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoPairDataModule
  init_args:
    batch_size: 32  # per device
    num_workers: 0
    # online validation on val; `validate --data.init_args.val_split val_offline` for the thesis's tables
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

# YOLO-inspired CNN on cnn-12-20-bg-rot-boom-medium, the CNN of `make reproduce` (SCALE=medium).
# The thesis's recipe (Adam 1e-3, batch 32, early stopping with patience 20 epochs), unchanged;
# only the dataset is smaller (5,000 pairs). Thesis: validation 8.39 cm, test 8.36 cm.
# python -m stereo_lightning fit --config configs/train/yolo-cnn-12-20-bg-rot-boom-medium.yaml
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
    root: datasets/cnn-12-20-bg-rot-boom-medium
    dataset_name: cnn-12-20-bg-rot-boom-medium
    batch_size: 32  # per device
    num_workers: 0
    val_split: val
    test_split: test
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: yolo-cnn-12-20-bg-rot-boom-medium}
early_stopping:
  patience_epochs: 20

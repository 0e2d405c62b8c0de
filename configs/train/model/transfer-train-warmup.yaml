# The CNN-LSTM of `make reproduce` (SCALE=medium): transfer-train from the YOLO-inspired CNN of the
# pairs with the boom. Beside the thesis's recipe, the transferred CNN stays frozen for the first
# epochs and then learns at a tenth of the head's rate (a random head's gradients otherwise wreck
# it; see SequenceRegressionTask); batch 8. Thesis: validation 1.61 cm, test 1.43 cm.
# Compose with a sequence dataset: python -m stereo_lightning fit --config configs/train/model/transfer-train-warmup.yaml --data.init_args.root datasets/<dataset> --model.init_args.cnn_checkpoint PATH
# (the run is named transfer-train-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo
    variant: transfer-train
    cnn_checkpoint: null  # REQUIRED: the best yolo CNN of the pairs (make reproduce passes it)
    input_size: [320, 180]  # (W, H) of each frame
    frames: 4
    hidden: 2048  # LSTM units per axis
    lr: 0.001
    cnn_lr_factor: 0.1  # the transferred CNN learns 10x slower than the random head (see the task)
    cnn_warmup_epochs: 3  # and stays frozen while the head learns to use it
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoSequenceDataModule
  init_args:
    frames: 4
    batch_size: 8  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

# CNN-LSTM Transfer-train on rnn-12-20-medium, the CNN-LSTM of `make reproduce` (SCALE=medium).
# Starts from the YOLO-inspired CNN trained on cnn-12-20-bg-rot-boom-medium (ground, rotation
# noise and the boom: the sequences have the boom). Thesis: validation 1.61 cm, test 1.43 cm.
# Beside the thesis's recipe, the transferred CNN stays frozen for the first epochs and then
# learns at a tenth of the head's rate (a random head's gradients otherwise wreck it; see
# SequenceRegressionTask).
# python -m stereo_lightning fit --config configs/train/transfer-train-rnn-12-20-medium.yaml --model.init_args.cnn_checkpoint PATH
model:
  class_path: stereo_lightning.tasks.SequenceRegressionTask
  init_args:
    cnn_arch: yolo
    variant: transfer-train
    cnn_checkpoint: null  # REQUIRED: the best yolo CNN of cnn-12-20-bg-rot-boom-medium (make reproduce passes it)
    input_size: [320, 180]  # (W, H) of each frame
    frames: 4
    hidden: 2048  # LSTM units per axis
    lr: 0.001
    cnn_lr_factor: 0.1
    cnn_warmup_epochs: 3
    weight_decay: 0.0
data:
  class_path: stereo_lightning.data.datamodules.StereoSequenceDataModule
  init_args:
    root: datasets/rnn-12-20-medium
    dataset_name: rnn-12-20-medium
    frames: 4
    batch_size: 8  # sequences per device
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs, name: transfer-train-rnn-12-20-medium}
early_stopping:
  patience_epochs: 20

# Beyond the thesis: the stereo key-point model (docs/keypoints.md): 13 A-10 landmarks as heat maps on
# each image, triangulated through the dataset's rig and fitted to the family's template.
# The key-point model of `make keypoints` and `make reproduce KEYPOINTS=1` (SCALE=medium).
# Compose with a pair dataset: python -m stereo_lightning fit --config configs/train/model/keypoint.yaml --data.init_args.root datasets/<dataset>
# (the run is named keypoint-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
# val_rmse is the whole estimator's position error (m): heat maps, triangulation and the fit.
model:
  class_path: stereo_lightning.tasks.KeypointTask
  init_args:
    input_size: [320, 180]  # (W, H) of each image; the pair is resized to it
    family: a10
    width: 16
    lr: 0.001
data:
  class_path: stereo_lightning.data.keypoint_data.KeypointPairDataModule
  init_args:
    batch_size: 16
    num_workers: 0
trainer:
  max_epochs: 100
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args: {save_dir: runs}
early_stopping:
  patience_epochs: 20

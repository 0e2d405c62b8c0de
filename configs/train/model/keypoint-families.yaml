# Beyond the thesis: one stereo key-point model for three receiver families (docs/keypoints.md): the
# A-10-class, the fighter and the transport (heat map k is landmark k of the family each pair
# shows; 13 maps, the A-10's count), each pair fitted to its own family's template. For a dataset
# that mixes the three (cnn-12-20-bg-rot-boom-medium-families; make keypoints --families).
# Compose with a pair dataset: python -m stereo_lightning fit --config configs/train/model/keypoint-families.yaml --data.init_args.root datasets/<dataset>
# (the run is named keypoint-<dataset> under runs/ unless --trainer.logger.init_args.name says otherwise)
# val_rmse is the whole estimator's position error (m): heat maps, triangulation and the fit.
model:
  class_path: stereo_lightning.tasks.KeypointTask
  init_args:
    input_size: [320, 180]  # (W, H) of each image; the pair is resized to it
    family: [a10, fighter, transport]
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

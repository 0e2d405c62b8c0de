"""LightningModules: the training behaviour around the networks of stereo_lightning.models."""

from stereo_lightning.tasks.base import BaseTask
from stereo_lightning.tasks.keypoint import KeypointTask
from stereo_lightning.tasks.pose import PoseRegressionTask, PoseSequenceRegressionTask
from stereo_lightning.tasks.regression import PositionRegressionTask, SequenceRegressionTask

__all__ = [
    "BaseTask",
    "KeypointTask",
    "PoseRegressionTask",
    "PoseSequenceRegressionTask",
    "PositionRegressionTask",
    "SequenceRegressionTask",
]

"""The shipped estimator: stereo key points finished by SGBM + ICP, behind one call
(``Estimator.load().estimate(left, right)``) and ``stereo-lightning estimate``."""

from stereo_lightning.estimator.estimator import Estimator

__all__ = ["Estimator"]

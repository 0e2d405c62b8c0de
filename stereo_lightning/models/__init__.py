"""The networks as plain ``torch.nn.Module``s: the thesis's CNNs and CNN-LSTM (docs/thesis.md §4).

Training behaviour lives elsewhere (the Lightning tasks); export and the live predictors need
only this package.
"""

from stereo_lightning.models.cnn import CNNSpec, StereoCNN
from stereo_lightning.models.cnn_lstm import CNNLSTM
from stereo_lightning.models.errors import (
    ArchitectureMismatch,
    InputSizeMismatch,
    ModelError,
    UnknownArchitecture,
)
from stereo_lightning.models.registry import (
    CNN_NAMES,
    VARIANTS,
    architecture_of,
    build_cnn,
    build_cnn_lstm,
    build_from_architecture,
    count_parameters,
    load_cnn_weights,
    load_model,
    load_weights,
    read_state_dict,
)

__all__ = [
    "CNNLSTM",
    "CNN_NAMES",
    "VARIANTS",
    "ArchitectureMismatch",
    "CNNSpec",
    "InputSizeMismatch",
    "ModelError",
    "StereoCNN",
    "UnknownArchitecture",
    "architecture_of",
    "build_cnn",
    "build_cnn_lstm",
    "build_from_architecture",
    "count_parameters",
    "load_cnn_weights",
    "load_model",
    "load_weights",
    "read_state_dict",
]

"""The ways a network refuses bad input. All are ValueErrors, so a CLI can map them to exit 2."""

from stereo_lightning.errors import InputError


class ModelError(InputError):
    """Base class: a model was asked for something it cannot be or do."""


class UnknownArchitecture(ModelError):
    """A CNN name or CNN-LSTM variant that the registry does not know."""


class ArchitectureMismatch(ModelError):
    """Weights of one architecture (or input size) offered to a network of another."""


class InputSizeMismatch(ModelError):
    """A tensor of the wrong shape reached a network's forward."""


class UnsafeCheckpoint(ModelError):
    """A checkpoint whose pickle asks for more than weights: refused, never unpickled in full."""

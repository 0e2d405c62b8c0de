"""A fitted SVR pipeline on disk as data only: its parameters in JSON, its arrays in ``.npz``.

A pickle (joblib's format) can name any Python callable, so loading a downloaded one may run
its code. The fitted pipeline is small and fully described by plain values and a few arrays:
HOG settings, the PCA mean and components, and either the support rows with their dual
coefficients (SVR) or a coefficient matrix (least squares). ``numpy.load`` reads the arrays
with ``allow_pickle=False``; anything else in the folder is refused.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
from sklearn.pipeline import Pipeline

from stereo_lightning import errors
from stereo_lightning.svr.pipeline import (
    FAMILIES,
    LINEAR_FAMILY,
    HogFeatures,
    LinearMap,
    OptionalPca,
    PositionRegressor,
)

PARAMS_FILE = "model.json"
ARRAYS_FILE = "model.npz"
# /3: parameters and arrays as data (/2 was a joblib pickle, which is never read).
KIND = "stereo_lightning.svr/3"
MAX_IMAGE_SIDE = 8192  # pixels: a model of a larger image is no model this project fits
_SVR_ARRAYS = ("target_mean_", "target_scale_", "feature_mean_", "support_rows_", "dual_coef_")


class ModelFileError(errors.InputError):
    """A model folder that is not a whole SVR model saved by this project."""


def save(pipeline: Pipeline, meta: dict, folder: Path) -> None:
    """Write ``pipeline`` (fitted by ``build_pipeline``) and ``meta`` (plain values) into
    ``folder``: the arrays first, the JSON last, so a folder with the JSON is whole."""
    hog, reduce, model = (pipeline.named_steps[name] for name in ("hog", "reduce", "model"))
    arrays: dict[str, np.ndarray] = {}
    fitted: dict = {"hog": hog.get_params(), "variance": reduce.variance}
    if reduce.components_ is not None:
        arrays["pca_mean"], arrays["pca_components"] = reduce.mean_, reduce.components_
    fitted["model"] = model.get_params()
    if model.family == LINEAR_FAMILY:
        arrays["linear_coef"], arrays["linear_intercept"] = model.model_.as_arrays()
    else:
        arrays.update({f"svr_{name}": getattr(model, name) for name in _SVR_ARRAYS})
        arrays["svr_intercept"] = model.intercept_
        fitted["feature_scale"] = float(model.feature_scale_)
        fitted["capped"] = list(model.capped_)
    folder.mkdir(parents=True, exist_ok=True)
    _write_atomic(folder / ARRAYS_FILE, lambda f: np.savez(f, **arrays))
    text = json.dumps({"kind": KIND, **meta, "fitted": fitted}, indent=2)
    _write_atomic(folder / PARAMS_FILE, lambda f: f.write(text.encode()))


def load(path: Path) -> tuple[Pipeline, dict]:
    """(pipeline, meta) from a run folder or either of its two model files."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    if not path.is_dir() and path.name not in (PARAMS_FILE, ARRAYS_FILE):
        raise ModelFileError(
            f"{path}: not a model saved by stereo_lightning.svr (a model is the run folder's "
            f"{PARAMS_FILE} + {ARRAYS_FILE}; pickles are never loaded)"
        )
    params_path, arrays_path = folder / PARAMS_FILE, folder / ARRAYS_FILE
    if not params_path.is_file() or not arrays_path.is_file():
        raise ModelFileError(f"{folder}: no saved SVR model ({PARAMS_FILE} + {ARRAYS_FILE})")
    try:
        meta = json.loads(params_path.read_text())
    except (ValueError, UnicodeDecodeError) as error:
        raise ModelFileError(f"{params_path}: not readable JSON ({error})") from None
    kind = meta.get("kind") if isinstance(meta, dict) else None
    if kind != KIND:
        raise ModelFileError(f"{params_path}: saved as {kind!r}, this version reads {KIND}")
    size = meta.get("size")
    if not (
        isinstance(size, list)
        and len(size) == 2
        and all(type(n) is int and 1 <= n <= MAX_IMAGE_SIDE for n in size)
    ):
        raise ModelFileError(f"{params_path}: size {size!r} is not [width, height] in pixels")
    try:
        with np.load(arrays_path, allow_pickle=False) as stored:
            arrays = {name: stored[name] for name in stored.files}
        pipeline = _rebuild(meta["fitted"], arrays)
        # One blank image through the whole pipeline: a hand-edited parameter or an array of
        # another shape fails here, in one line, not in the middle of predicting a split.
        with np.errstate(all="ignore"):
            pipeline.predict(np.zeros((1, size[1], size[0], 3), np.uint8))
    except (
        ValueError, KeyError, TypeError, IndexError, AttributeError, ArithmeticError, OSError,
        zipfile.BadZipFile,
    ) as error:  # fmt: skip
        detail = (str(error).strip().splitlines() or [""])[0][:200]
        raise ModelFileError(
            f"{folder}: a damaged or edited SVR model ({type(error).__name__}: {detail})"
        ) from None
    return pipeline, {k: v for k, v in meta.items() if k != "fitted"}


def _rebuild(fitted: dict, arrays: dict[str, np.ndarray]) -> Pipeline:
    hog = HogFeatures(**fitted["hog"])
    reduce = OptionalPca(fitted["variance"])
    reduce.mean_, reduce.components_ = arrays.get("pca_mean"), arrays.get("pca_components")
    if (reduce.components_ is None) != (fitted["variance"] is None):
        raise KeyError("pca_components")
    model = PositionRegressor(**fitted["model"])
    if model.family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, not {model.family!r}")
    if model.family == LINEAR_FAMILY:
        model.model_ = LinearMap(arrays["linear_coef"], arrays["linear_intercept"])
    else:
        for name in _SVR_ARRAYS:
            setattr(model, name, arrays[f"svr_{name}"])
        model.intercept_ = arrays["svr_intercept"]
        model.feature_scale_ = float(fitted["feature_scale"])
        model.capped_ = [bool(c) for c in fitted["capped"]]
    return Pipeline([("hog", hog), ("reduce", reduce), ("model", model)])


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)

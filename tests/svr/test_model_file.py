"""A saved SVR model that was edited by hand (its model.json) or whose arrays do not fit each
other (model.npz) is refused in one line when it is loaded, never in a traceback while
predicting."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stereo_lightning.svr import model_file
from stereo_lightning.svr.pipeline import build_pipeline

SIZE = (64, 36)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, size=(20, SIZE[1], SIZE[0], 3), dtype=np.uint8)
    labels = rng.normal(size=(20, 3)) * 5
    params = {"hog__colour": "rgb", "hog__cell_size": 8, "hog__bins": 5,
              "hog__cells_per_block": 2, "reduce__variance": 0.9, "model__family": "svr",
              "model__kernel": "rbf", "model__C": 10.0}  # fmt: skip
    pipeline = build_pipeline(params).fit(images, labels)
    folder = tmp_path_factory.mktemp("svr") / "run"
    model_file.save(pipeline, {"params": {}, "view": "left", "size": list(SIZE)}, folder)
    return folder


def _copy(saved, tmp_path):
    import shutil

    return shutil.copytree(saved, tmp_path / "edited")


EDITS = {
    "cell size a string": lambda m: m["fitted"]["hog"].update(cell_size="eight"),
    "cell size zero": lambda m: m["fitted"]["hog"].update(cell_size=0),
    "unknown family": lambda m: m["fitted"]["model"].update(family="forest"),
    "feature scale a string": lambda m: m["fitted"].update(feature_scale="big"),
    "fitted a list": lambda m: m.update(fitted=[]),
    "capped a number": lambda m: m["fitted"].update(capped=5),
    "size a string": lambda m: m.update(size="large"),
    "size huge": lambda m: m.update(size=[10**9, 10**9]),
}


@pytest.mark.parametrize("edit", EDITS)
def test_a_hand_edited_model_json_is_one_line(saved, tmp_path, edit):
    model_file.load(saved)  # the saved model loads
    folder = _copy(saved, tmp_path)
    params = json.loads((folder / model_file.PARAMS_FILE).read_text())
    EDITS[edit](params)
    (folder / model_file.PARAMS_FILE).write_text(json.dumps(params))
    with pytest.raises(model_file.ModelFileError) as refused:
        model_file.load(folder)
    assert "\n" not in str(refused.value)


@pytest.mark.parametrize("name", ["svr_support_rows_", "pca_components", "svr_dual_coef_"])
def test_an_array_of_the_wrong_shape_is_one_line(saved, tmp_path, name):
    folder = _copy(saved, tmp_path)
    with np.load(folder / model_file.ARRAYS_FILE) as stored:
        arrays = {key: stored[key] for key in stored.files}
    arrays[name] = arrays[name][:, :-1] if arrays[name].ndim > 1 else arrays[name][:-1]
    np.savez(folder / model_file.ARRAYS_FILE, **arrays)
    with pytest.raises(model_file.ModelFileError, match="damaged or edited") as refused:
        model_file.load(folder)
    assert "\n" not in str(refused.value)

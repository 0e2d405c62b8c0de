"""The two jobs: `fit` (search, over-fit rule, retrain, test, report) and `predict`.

A fit run is written into a hidden staging folder beside `out` and renamed when complete, so
`out` either holds a whole run or does not exist; an existing `out` is never touched.
"""

from __future__ import annotations

import os
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from stereo_lightning import __version__, errors
from stereo_lightning.dataset.manifest import HOLDOUT, TEST, TRAIN
from stereo_lightning.evaluation.metrics import position_metrics
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.svr import model_file
from stereo_lightning.svr.bank import build_bank
from stereo_lightning.svr.data import load_split, native_size, split_counts
from stereo_lightning.svr.pipeline import build_pipeline
from stereo_lightning.svr.report import (
    write_figures_and_tensorboard,
    write_json,
    write_predictions,
)
from stereo_lightning.svr.search import Grid, SearchSettings, describe, select_model

REPORT_FILE = "report.json"
TEST_PREDICTIONS_FILE = "test_predictions.parquet"


InputError = errors.InputError  # what a bad --data, --out or --model raises here


def fit(
    data: Path,
    out: Path,
    grid: Grid,
    view: str,
    size: tuple[int, int] | None = None,
    settings: SearchSettings = SearchSettings(),  # noqa: B008  (frozen, so one is shared safely)
    log=print,
) -> dict:
    data, out = Path(data), Path(out)
    refuse_destructive_output(out, [data], folder=True)
    if out.exists():
        raise InputError(f"{out} already exists; choose a new --out (nothing was overwritten)")
    started = time.perf_counter()
    counts = split_counts(data)
    size = size or native_size(data)
    train, holdout, test = (load_split(data, s, size, view) for s in (TRAIN, HOLDOUT, TEST))
    log(f"{data}: {len(train)} train, {len(holdout)} holdout, {len(test)} test at {size}, {view}")

    staging = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    try:
        selection, bank_seconds = _select(train, holdout, grid, settings, staging, log)
        # Retrain the winner on all non-test data, from images this time.
        non_test_images = np.concatenate([train.images, holdout.images])
        non_test_labels = np.concatenate([train.labels, holdout.labels])
        model = build_pipeline(selection.winner).fit(non_test_images, non_test_labels)
        non_test_predicted = model.predict(non_test_images)
        test_predicted = model.predict(test.images)
        report = _report(data, counts, view, size, grid, settings, selection, bank_seconds)
        report["metrics"] = {
            "non_test": position_metrics(non_test_predicted, non_test_labels),
            "test": position_metrics(test_predicted, test.labels),
        }
        meta = {"params": selection.winner, "view": view, "size": list(size)}
        model_file.save(model, {**meta, "dataset": str(data)}, staging)
        write_predictions(
            staging / TEST_PREDICTIONS_FILE, test.sample_ids, TEST, test.labels, test_predicted
        )
        report["figures"] = write_figures_and_tensorboard(
            staging,
            report,
            {"train": (non_test_predicted, non_test_labels), "test": (test_predicted, test.labels)},
        )
        report["seconds"]["total"] = time.perf_counter() - started
        write_json(report, staging / REPORT_FILE)
        if out.exists():
            raise InputError(f"{out} appeared while fitting; the run stays in {staging}")
        out.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging, out)
    except BaseException:
        if not (staging / REPORT_FILE).exists():
            shutil.rmtree(staging, ignore_errors=True)
        raise
    test_metrics = report["metrics"]["test"]
    log(
        f"winner {report['winner']['name']}: test RMSE {test_metrics['rmse_m']:.4f} m, "
        f"R² {test_metrics['r2']:.4f}; run in {out}"
    )
    return report


def _select(train, holdout, grid: Grid, settings: SearchSettings, staging: Path, log):
    """The search over ``grid`` on a HOG + PCA bank of the train and holdout images (the
    test images stay out of model selection); returns the selection and the bank's seconds."""
    bank_dir = staging / "feature_bank"
    started = time.perf_counter()
    build_bank(np.concatenate([train.images, holdout.images]), bank_dir, grid.hog_settings(),
               settings.n_jobs)  # fmt: skip
    bank_seconds = time.perf_counter() - started
    log(f"HOG feature bank: {len(grid.hog_settings())} settings in {bank_seconds:.1f} s")
    selection = select_model(grid.candidates(), str(bank_dir), train.labels, holdout.labels,
                             settings, log=log)  # fmt: skip
    shutil.rmtree(bank_dir)
    return selection, bank_seconds


def _report(data: Path, counts: dict, view, size, grid: Grid, settings: SearchSettings,
            selection, bank_seconds: float) -> dict:  # fmt: skip
    """The run's report.json before its metrics, figures and total time: what was searched
    and what won."""
    return {
        "dataset": str(data),
        "splits": counts,
        "view": view,
        "size": list(size),
        "seed": settings.seed,
        "n_jobs": settings.n_jobs,
        "grid": grid.as_dict(),
        "candidates": len(grid.candidates()),
        "overfit_ratio": settings.overfit_ratio,
        "seconds": {
            "feature_bank": bank_seconds,
            "search": selection.seconds,
        },
        "searches": selection.rounds,
        "removed_overfitters": selection.removed,
        "top_candidates": selection.top,
        "winner": {
            "params": selection.winner,
            "name": describe(selection.winner),
            "train_rmse": selection.winner_train_rmse,
            "holdout_rmse": selection.winner_holdout_rmse,
        },
        "versions": _versions(),
    }


def load_bundle(path: Path) -> dict:
    """A saved fit (its pipeline, parameters, view and size): ``path`` is the run folder or
    one of its model files; read as data (JSON + npz), never unpickled."""
    try:
        pipeline, meta = model_file.load(path)
    except model_file.ModelFileError as error:
        raise InputError(str(error)) from None
    return {**meta, "pipeline": pipeline}


def predict(model: Path, data: Path, split: str, out: Path, log=print) -> Path:
    """Predictions of a saved fit for one split, as Parquet (see `write_predictions`)."""
    out = Path(out)
    refuse_destructive_output(out, [model, data])
    if out.exists():
        raise InputError(f"{out} already exists; choose a new --out (nothing was overwritten)")
    bundle = load_bundle(model)
    arrays = load_split(Path(data), split, tuple(bundle["size"]), bundle["view"])
    predicted = bundle["pipeline"].predict(arrays.images)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_predictions(out, arrays.sample_ids, split, arrays.labels, predicted)
    metrics = position_metrics(predicted, arrays.labels)
    log(f"{len(arrays)} {split} predictions in {out}: RMSE {metrics['rmse_m']:.4f} m")
    return out


def _versions() -> dict:
    import skimage
    import sklearn

    return {
        "stereo_lightning": __version__,
        "scikit-learn": sklearn.__version__,
        "scikit-image": skimage.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }

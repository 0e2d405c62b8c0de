"""Two estimators' answers on the same frames, averaged per axis with what was fitted on
validation.

    python -m stereo_lightning.tracking.fusion --first hybrid.parquet \\
        --second keypoints.parquet --out fused.parquet [--fit-split val] \\
        [--method inverse-variance|axis]

Why: on the sequences' frames the hybrid's (SGBM + ICP) and the key points' position errors
are nearly uncorrelated (−0.1 in depth on the 12–20 m validation frames), so a weighted mean
of the two is sharper than either, where tracking one of them over four frames is not
(docs/keypoints.md, "Two estimates per frame"). ``inverse-variance`` (the default) weighs each
frame's two estimates per axis by the inverse of their variances, each σ first scaled by its
estimator's per-axis temperature fitted to 68.3 % coverage on the ``--fit-split`` rows: where
one of them knows it is lost (the key points' σ in half the light) the other answers, which
one weight per axis cannot do. ``axis`` uses one weight per axis for every frame, the one that
minimises the mean's squared error on the ``--fit-split`` rows, σ carried as for independent
errors. Every other split is only scored, and the file keeps the first's attitude. What was
fitted is written beside the output (``<out>.weights.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from stereo_lightning.console import program
from stereo_lightning.errors import InputError, check_parquet_out, exit_on_input_error


def axis_weights(first_error: np.ndarray, second_error: np.ndarray) -> np.ndarray:
    """(3,) the weight of the second estimate per axis that minimises the mean squared error
    of (1 − w)·first + w·second, from (N, 3) errors of each; clipped to [0, 1]."""
    weights = []
    for axis in range(first_error.shape[1]):
        a, b = first_error[:, axis], second_error[:, axis]
        spread = float(np.mean((a - b) ** 2))
        # d/dw E[((1 − w) a + w b)²] = 0 → w = E[a (a − b)] / E[(a − b)²]
        weights.append(0.0 if spread == 0 else float(np.mean(a * (a - b))) / spread)
    return np.clip(np.array(weights), 0.0, 1.0)


def averaged(first, second, weights, first_sigma=None, second_sigma=None):
    """(position, σ) of (1 − w)·first + w·second per axis, for one estimate or (N, 3) of
    them; σ as for independent errors (None where either σ is)."""
    weights = np.asarray(weights, dtype=float)
    position = (1 - weights) * np.asarray(first, float) + weights * np.asarray(second, float)
    if first_sigma is None or second_sigma is None:
        return position, None
    sigma = np.hypot((1 - weights) * np.asarray(first_sigma, float),
                     weights * np.asarray(second_sigma, float))  # fmt: skip
    return position, sigma


METHODS = ("inverse-variance", "axis")
TEMPERATURE_METHOD = "coverage-per-axis"  # as make keypoints fits σ (pipelines.scored)


def inverse_variance(first, second, first_sigma, second_sigma):
    """(position, σ) of the per-axis inverse-variance mean of two estimates (one, or (N, 3)
    of them) with calibrated σ. Where one σ is not a finite positive number the other
    estimate answers alone, with its σ."""
    first, second = np.asarray(first, float), np.asarray(second, float)
    v1, v2 = (np.square(np.asarray(s, float)) for s in (first_sigma, second_sigma))
    v1 = np.where(np.isfinite(v1) & (v1 > 0), v1, np.inf)
    v2 = np.where(np.isfinite(v2) & (v2 > 0), v2, np.inf)
    both_lost = np.isinf(v1) & np.isinf(v2)
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.where(np.isinf(v2), 0.0, np.where(np.isinf(v1), 1.0, v1 / (v1 + v2)))
        variance = np.where(np.isinf(v1), v2, np.where(np.isinf(v2), v1, v1 * v2 / (v1 + v2)))
    weight = np.where(both_lost, 0.0, weight)
    position = (1 - weight) * first + weight * second
    return position, np.sqrt(np.where(both_lost, np.nan, variance))


def fit_fusion(first_error, first_sigma, second_error, second_sigma, method: str) -> dict:
    """What ``method`` fits on validation rows: ``second_weight`` per axis (axis), or each
    estimator's per-axis σ ``temperatures`` (inverse-variance)."""
    if method == "axis":
        return {"method": method,
                "second_weight": axis_weights(first_error, second_error).tolist()}  # fmt: skip
    from stereo_lightning.evaluation.calibration import fit_temperature

    pairs = ((first_error, first_sigma), (second_error, second_sigma))
    temperatures = [fit_temperature(e, s, TEMPERATURE_METHOD).tolist() for e, s in pairs]
    return {"method": method, "temperatures": temperatures}


def fuse(fitted: dict, first, second, first_sigma=None, second_sigma=None):
    """(position, σ) of two estimates under ``fitted`` (``fit_fusion``'s, or an estimator
    weights file's ``averaging``: a dict with ``second_weight`` alone is the axis method)."""
    if fitted.get("method", "axis") == "axis":
        return averaged(first, second, fitted["second_weight"], first_sigma, second_sigma)
    first_temperature, second_temperature = (np.asarray(t, float) for t in fitted["temperatures"])
    return inverse_variance(first, second, np.asarray(first_sigma, float) * first_temperature,
                            np.asarray(second_sigma, float) * second_temperature)  # fmt: skip


def fused_table(first_path: Path, second_path: Path, fit_split: str,
                method: str = "inverse-variance", fitted: dict | None = None):  # fmt: skip
    """The fused predictions (a table in the predictions format) and what was fitted;
    ``fitted``: what another pair of files' validation rows fitted (``--fitted``), applied
    as it is (then no row need be of ``fit_split``)."""
    from stereo_lightning.dataset import DatasetError
    from stereo_lightning.evaluation.predictions import (
        ATTITUDE_PRED_COLUMNS,
        ATTITUDE_TRUE_COLUMNS,
        SIGMA_COLUMNS,
        predictions_table,
        read_predictions,
    )

    first, second = read_predictions(first_path, "first"), read_predictions(second_path, "second")
    if first.split is None and fitted is None:
        raise DatasetError(f"{first_path}: no split column, so no rows to fit the weights on")
    row_of = {int(s): i for i, s in enumerate(second.sample_ids.tolist())}
    missing = [int(s) for s in first.sample_ids if int(s) not in row_of]
    if missing:
        raise DatasetError(f"{second_path}: lacks {len(missing)} of the frames of {first_path} "
                           f"(sample {missing[0]}, …)")  # fmt: skip
    matched = np.array([row_of[int(s)] for s in first.sample_ids])
    if not np.allclose(first.true, second.true[matched], atol=1e-6):
        raise DatasetError(f"{first_path} and {second_path} disagree on the truth: not the same "
                           "set's frames")  # fmt: skip
    method = method if fitted is None else fitted.get("method", "axis")
    fitting = first.split == fit_split
    if fitted is None and not fitting.any():
        raise InputError(f"--fit-split {fit_split!r}: no such rows in {first_path}")
    if method not in METHODS:
        raise InputError(f"--method {method!r}: one of {', '.join(METHODS)}")
    if method == "inverse-variance" and (first.sigma is None or second.sigma is None):
        missing = first_path if first.sigma is None else second_path
        raise DatasetError(f"{missing}: no σ columns, which --method inverse-variance weighs by")
    first_error = first.predicted - first.true
    second_error = second.predicted[matched] - first.true
    second_sigma = None if second.sigma is None else second.sigma[matched]

    def rows(sigma):
        return None if sigma is None else sigma[fitting]

    if fitted is None:
        fitted = fit_fusion(first_error[fitting], rows(first.sigma), second_error[fitting],
                            rows(second_sigma), method)  # fmt: skip
    predicted, sigma = fuse(fitted, first.predicted, second.predicted[matched], first.sigma,
                            second_sigma)  # fmt: skip
    extra = {}
    if sigma is not None:
        extra.update({name: sigma[:, k] for k, name in enumerate(SIGMA_COLUMNS)})
    for names, values in ((ATTITUDE_PRED_COLUMNS, first.attitude_pred),
                          (ATTITUDE_TRUE_COLUMNS, first.attitude_true)):  # fmt: skip
        if values is not None:
            extra.update({name: values[:, k] for k, name in enumerate(names)})
    metadata = {"stereo_lightning.model": f"fused {first_path.name} + {second_path.name}",
                "stereo_lightning.fusion": json.dumps(fitted)}  # fmt: skip
    table = predictions_table(first.sample_ids, predicted, first.true, list(first.split),
                              metadata=metadata, extra=extra)  # fmt: skip
    return table, fitted


def describe(fitted: dict, names: tuple[str, str] = ("the first", "the second")) -> str:
    """One phrase of what was fitted, for a log line or a model card (``names``: the two
    estimators', possessive)."""
    if fitted.get("method", "axis") == "axis":
        weights = " / ".join(f"{w:.2f}" for w in fitted["second_weight"])
        return f"with one weight of {names[1]} per axis, {weights} (x / y / z)"
    first, second = (" / ".join(f"{t:.2f}" for t in ts) for ts in fitted["temperatures"])
    return (f"by the inverse of each calibrated variance ({names[0]} σ × {first}, {names[1]} "
            f"× {second}, x / y / z)")  # fmt: skip


def parser() -> argparse.ArgumentParser:
    found = argparse.ArgumentParser(prog=program("python -m stereo_lightning.tracking.fusion"),
                                    description=__doc__.splitlines()[0])  # fmt: skip
    found.add_argument("--first", type=Path, required=True, help="one estimator's predictions")
    found.add_argument("--second", type=Path, required=True,
                       help="another's, on the same frames")  # fmt: skip
    found.add_argument("--out", type=Path, required=True, help="the fused predictions (.parquet)")
    found.add_argument("--fit-split", default="val", help="the rows the weights are fitted on")
    found.add_argument("--method", choices=METHODS, default="inverse-variance",
                       help="per frame by the calibrated σ, or one weight per axis")  # fmt: skip
    found.add_argument("--fitted", type=Path,
                       help="a .weights.json another fusion wrote: apply what it fitted (a "
                       "shifted test set's files with the clean validation's fit)")  # fmt: skip
    found.add_argument("--overwrite", action="store_true")
    return found


def read_fitted(path: Path) -> dict:
    """A ``.weights.json`` as ``fuse`` reads it; one line naming the file where it is not."""
    try:
        found = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"--fitted {path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(
            f"--fitted {path}: not a fusion's weights ({type(error).__name__})"
        ) from None
    method = found.get("method", "axis") if isinstance(found, dict) else None
    needs = {"axis": "second_weight", "inverse-variance": "temperatures"}.get(method)
    if needs is None or needs not in found:
        raise InputError(f"--fitted {path}: not a fusion's weights (no method and what it fitted)")
    return {k: v for k, v in found.items() if k not in ("fit_split", "fitted")}


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    from stereo_lightning.dataset.atomic import write_table

    args = parser().parse_args(argv)
    check_parquet_out(args.out, args.overwrite, {"--first": args.first, "--second": args.second})
    given = None if args.fitted is None else read_fitted(args.fitted)
    if (
        given is not None
        and args.fitted.resolve() == args.out.with_suffix(".weights.json").resolve()
    ):
        raise InputError(f"--fitted {args.fitted}: the file --out would write beside it")
    table, fitted = fused_table(args.first, args.second, args.fit_split, args.method, given)
    write_table(table, args.out)
    weights_file = args.out.with_suffix(".weights.json")
    where = args.fit_split if given is None else str(args.fitted)
    source = {"fit_split": args.fit_split} if given is None else {"fitted": str(args.fitted)}
    weights_file.write_text(json.dumps({**fitted, **source}) + "\n")
    print(f"wrote {args.out} ({table.num_rows} rows; {describe(fitted)}, fitted on {where})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Two estimators' answers on the same frames, averaged per axis with weights fitted on
validation.

    python -m stereo_lightning.tracking.fusion --first hybrid.parquet \\
        --second keypoints.parquet --out fused.parquet [--fit-split val]

Why: on the sequences' frames the hybrid's (SGBM + ICP) and the key points' position errors
are nearly uncorrelated (−0.1 in depth on the 12–20 m validation frames), so a weighted mean
of the two is sharper than either, where tracking one of them over four frames is not
(docs/keypoints.md, "Two estimates per frame"). Each axis's weight is the one that minimises
the mean squared error of the mean on the ``--fit-split`` rows, from the two errors'
covariance there, clipped to [0, 1]; every other split is only scored. σ is carried as for
independent errors, √((1 − w)² σ₁² + w² σ₂²), and the file keeps the first's attitude. The
weights are written beside the output (``<out>.weights.json``).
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


def fused_table(first_path: Path, second_path: Path, fit_split: str):
    """The fused predictions (a table in the predictions format) and the weights."""
    from stereo_lightning.dataset import DatasetError
    from stereo_lightning.evaluation.predictions import (
        ATTITUDE_PRED_COLUMNS,
        ATTITUDE_TRUE_COLUMNS,
        SIGMA_COLUMNS,
        predictions_table,
        read_predictions,
    )

    first, second = read_predictions(first_path, "first"), read_predictions(second_path, "second")
    if first.split is None:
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
    fitting = first.split == fit_split
    if not fitting.any():
        raise InputError(f"--fit-split {fit_split!r}: no such rows in {first_path}")
    first_error = first.predicted - first.true
    second_error = second.predicted[matched] - first.true
    weights = axis_weights(first_error[fitting], second_error[fitting])
    predicted, sigma = averaged(
        first.predicted, second.predicted[matched], weights, first.sigma,
        None if second.sigma is None else second.sigma[matched],
    )  # fmt: skip
    extra = {}
    if sigma is not None:
        extra.update({name: sigma[:, k] for k, name in enumerate(SIGMA_COLUMNS)})
    for names, values in ((ATTITUDE_PRED_COLUMNS, first.attitude_pred),
                          (ATTITUDE_TRUE_COLUMNS, first.attitude_true)):  # fmt: skip
        if values is not None:
            extra.update({name: values[:, k] for k, name in enumerate(names)})
    metadata = {"stereo_lightning.model": f"fused {first_path.name} + {second_path.name}",
                "stereo_lightning.fusion_weights": json.dumps(weights.tolist())}  # fmt: skip
    table = predictions_table(first.sample_ids, predicted, first.true, list(first.split),
                              metadata=metadata, extra=extra)  # fmt: skip
    return table, weights


def parser() -> argparse.ArgumentParser:
    found = argparse.ArgumentParser(prog=program("python -m stereo_lightning.tracking.fusion"),
                                    description=__doc__.splitlines()[0])  # fmt: skip
    found.add_argument("--first", type=Path, required=True, help="one estimator's predictions")
    found.add_argument("--second", type=Path, required=True,
                       help="another's, on the same frames")  # fmt: skip
    found.add_argument("--out", type=Path, required=True, help="the fused predictions (.parquet)")
    found.add_argument("--fit-split", default="val", help="the rows the weights are fitted on")
    found.add_argument("--overwrite", action="store_true")
    return found


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    from stereo_lightning.dataset.atomic import write_table

    args = parser().parse_args(argv)
    check_parquet_out(args.out, args.overwrite, {"--first": args.first, "--second": args.second})
    table, weights = fused_table(args.first, args.second, args.fit_split)
    write_table(table, args.out)
    weights_file = args.out.with_suffix(".weights.json")
    weights_file.write_text(json.dumps({"second_weight": weights.tolist(),
                                        "fit_split": args.fit_split}) + "\n")  # fmt: skip
    print(
        f"wrote {args.out} ({table.num_rows} rows; weight of the second per axis "
        f"{' / '.join(f'{w:.2f}' for w in weights)}, fitted on {args.fit_split})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

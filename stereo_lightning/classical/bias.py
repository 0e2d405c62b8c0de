"""The classical fit's systematic position error, measured on validation and taken off.

SGBM + ICP on the studio's renders is not only noisy but biased: the sensed surface lies
about a centimetre inside the receiver's (the renders' shading and specular highlight,
docs/keypoints.md), so ICP settles a little too far and a little too far out to the side,
by about 0.6–0.9 % of the lateral and vertical offsets. The depth pass of the same renders
gives ICP no bias, so it is the sensing of these images, not the rig or the model: a bias of
the camera and scene, to be calibrated as a camera is, on pairs with known truth.

``fit_bias`` fits, per axis, the error as a function of the estimate on the validation rows
where ICP decided, once by least squares and once more without the rows beyond three robust σ
of that fit (gross misses are not the bias); ``AxisBias.correct`` subtracts it. ``quadratic``
(the default ``--model``): error_a = offset_a + the estimate's x, y, z, x², y², z², each times
a coefficient of the axis's own. The depth error grows with the square of the receiver's offset from
the optical axis, which an affine fit per axis cannot follow: on the reproduction's 640 × 360
validation pairs (each corrected by the other fold's fit) it takes the hybrid from 4.55 to
4.05 cm RMSE, and on its sequences' validation frames from 5.08 to 4.60 (docs/keypoints.md,
"ICP's bias"). ``affine``: error_a = slope_a · estimate_a + offset_a.

``python -m stereo_lightning.classical.bias --predictions F --out G`` writes F with its ICP
rows corrected: the test rows (and any other split) by the fit on all of F's validation rows,
each validation row by the fit on the other half of them (two folds), so that no row is
corrected by a fit that saw it and ``evaluate`` can still calibrate σ on validation. ``--fit-on
C`` fits on C's validation rows instead and corrects every ICP row of F with that fit (F
another run of the same camera, none of its rows in C's fit). ``--by-family DATA`` fits each
receiver family of a set that mixes them on its own rows (the bias follows the receiver's
shape). numpy and pyarrow only.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from stereo_lightning.console import program
from stereo_lightning.dataset import DatasetError
from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.errors import InputError, check_writable_folder, exit_on_input_error
from stereo_lightning.evaluation.predictions import (
    PREDICTED_COLUMNS,
    TRUE_COLUMNS,
    read_predictions_table,
)
from stereo_lightning.output_guard import refuse_destructive_output

# The hybrid's paths where ICP's fit is the answer (classical.hybrid.PATHS); a file of SGBM +
# ICP alone has no path column, and there every row that did not fail is ICP's.
ICP_PATHS = ("classical", "classical-from-learned", "sparse-from-learned")
# Fewer rows than this and three slopes and offsets are not worth fitting…
MIN_PAIRS = 30
# …so a file's own validation rows, corrected by the other fold's fit, need twice as many.
MIN_VALIDATION_PAIRS = 2 * MIN_PAIRS
MODELS = ("quadratic", "affine")
DEFAULT_MODEL = "quadratic"
ROBUST_SIGMAS = 3.0
METADATA_KEY = b"stereo_lightning.bias"


def quadratic_terms(position: np.ndarray) -> np.ndarray:
    """(..., 6): x, y, z, x², y², z² of positions (..., 3), the quadratic model's terms."""
    position = np.asarray(position, dtype=float)
    return np.concatenate([position, position**2], axis=-1)


@dataclass(frozen=True)
class AxisBias:
    """error_a = slope_a · estimate_a + offset_a, per axis (x, y, z), fitted on ``pairs``;
    with ``quadratic`` (3 rows of 6), error_a = offset_a + quadratic_terms(estimate) ·
    quadratic[a] instead (``slope`` then holds each axis's own linear coefficient, shown)."""

    slope: tuple[float, float, float]
    offset_m: tuple[float, float, float]
    pairs: int
    quadratic: tuple[tuple[float, ...], ...] | None = None

    def correct(self, position: np.ndarray) -> np.ndarray:
        """Positions (..., 3) less the error the fit expects at them (it was fitted against
        the estimate, which is what a live pair has)."""
        position = np.asarray(position, dtype=float)
        if self.quadratic is None:
            return position - (np.asarray(self.slope) * position + np.asarray(self.offset_m))
        expected = quadratic_terms(position) @ np.asarray(self.quadratic).T
        return position - (expected + np.asarray(self.offset_m))

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_dict(cls, found: dict) -> AxisBias:
        """A fit as ``to_json`` writes it (or as an estimator weights file keeps it)."""
        try:
            quadratic = found.get("quadratic")
            bias = cls(tuple(found["slope"]), tuple(found["offset_m"]), int(found["pairs"]),
                       None if quadratic is None else tuple(tuple(map(float, row))
                                                            for row in quadratic))  # fmt: skip
        except (AttributeError, KeyError, TypeError, ValueError) as error:
            raise DatasetError(f"not an axis bias: {error}") from None
        if len(bias.slope) != 3 or len(bias.offset_m) != 3:
            raise DatasetError("an axis bias has three slopes and three offsets")
        if bias.quadratic is not None and [len(r) for r in bias.quadratic] != [6, 6, 6]:
            raise DatasetError("a quadratic bias has six coefficients for each of three axes")
        return bias

    @classmethod
    def from_json(cls, text: str) -> AxisBias:
        return cls.from_dict(json.loads(text))


def biases_from_json(text: str) -> dict[str, AxisBias]:
    """A written fit (``--bias-out``, or a corrected file's metadata) by group: one fit under
    the key "" or, fitted ``--by-family``, one per family."""
    found = json.loads(text)
    if isinstance(found, dict) and "slope" in found:
        return {"": AxisBias.from_json(text)}
    if not isinstance(found, dict):
        raise DatasetError("not an axis bias, nor one per group")
    return {group: AxisBias.from_json(json.dumps(fit)) for group, fit in found.items()}


def fit_bias(predicted: np.ndarray, true: np.ndarray, model: str = DEFAULT_MODEL) -> AxisBias:
    """The per-axis bias of ``predicted`` (N, 3) against ``true`` (N, 3), robustly, by
    ``model`` (one of MODELS)."""
    if model not in MODELS:
        raise InputError(f"--model {model!r}: one of {', '.join(MODELS)}")
    predicted, true = (np.asarray(a, dtype=float) for a in (predicted, true))
    if len(predicted) < MIN_PAIRS:
        raise InputError(
            f"{len(predicted)} validation pairs decided by ICP: at least {MIN_PAIRS} are needed "
            "to fit its bias"
        )
    quadratic = model == "quadratic"
    slopes, offsets, rows = [], [], []
    for axis in range(3):
        error = predicted[:, axis] - true[:, axis]
        terms = quadratic_terms(predicted) if quadratic else predicted[:, axis : axis + 1]
        design = np.c_[terms, np.ones(len(error))]
        kept = np.ones(len(error), dtype=bool)
        for _ in range(2):  # least squares, then again without the gross misses
            coefficients, *_ = np.linalg.lstsq(design[kept], error[kept], rcond=None)
            residual = error - design @ coefficients
            spread = 1.4826 * np.median(np.abs(residual - np.median(residual)))
            kept = np.abs(residual) <= ROBUST_SIGMAS * max(spread, 1e-6)
        slopes.append(float(coefficients[axis if quadratic else 0]))
        offsets.append(float(coefficients[-1]))
        rows.append(tuple(float(c) for c in coefficients[:-1]))
    return AxisBias(tuple(slopes), tuple(offsets), len(predicted),
                    tuple(rows) if quadratic else None)  # fmt: skip


def icp_rows(table: pa.Table) -> np.ndarray:
    """Which rows hold ICP's own fit: the hybrid's ICP paths, or SGBM + ICP's rows that did
    not fail."""
    names = table.schema.names
    if "path" in names:
        return np.isin(np.asarray(table.column("path").to_pylist(), dtype=object), ICP_PATHS)
    if "failed" in names:
        return ~np.asarray(table.column("failed").to_pylist(), dtype=bool)
    return np.ones(table.num_rows, dtype=bool)


def validation_icp_rows(table: pa.Table) -> int:
    """How many validation rows hold ICP's own fit (what ``fit_bias`` would be fitted on)."""
    if "split" not in table.schema.names:
        return 0
    split = np.asarray(table.column("split").to_pylist(), dtype=object)
    return int(np.sum(icp_rows(table) & (split == "val")))


def _columns(table: pa.Table, names) -> np.ndarray:
    return np.stack([table.column(n).to_numpy().astype(float) for n in names], axis=1)


def _checked(table: pa.Table) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The estimates, the truths and the split of a predictions table."""
    wanted = ("split", *PREDICTED_COLUMNS, *TRUE_COLUMNS)
    missing = [c for c in wanted if c not in table.schema.names]
    if missing:
        raise DatasetError(f"a predictions file without {', '.join(missing)}")
    split = np.asarray(table.column("split").to_pylist(), dtype=object)
    return _columns(table, PREDICTED_COLUMNS), _columns(table, TRUE_COLUMNS), split


def fit_bias_from(table: pa.Table, model: str = DEFAULT_MODEL) -> AxisBias:
    """The bias of a predictions table's validation rows decided by ICP."""
    predicted, true, split = _checked(table)
    if not (split == "val").any():
        raise InputError("the predictions hold no validation rows to fit the bias on")
    validation = icp_rows(table) & (split == "val")
    return fit_bias(predicted[validation], true[validation], model)


def _with_positions(table: pa.Table, positions: np.ndarray, fit_json: str) -> pa.Table:
    for axis, name in enumerate(PREDICTED_COLUMNS):
        index = table.schema.get_field_index(name)
        table = table.set_column(index, name, pa.array(positions[:, axis]))
    metadata = {**(table.schema.metadata or {}), METADATA_KEY: fit_json.encode()}
    return table.replace_schema_metadata(metadata)


def corrected_table(table: pa.Table, bias: AxisBias) -> pa.Table:
    """``table`` with every ICP row corrected by a fit made elsewhere (a clean validation
    split's, applied to a shifted test set: none of its rows may be in that fit)."""
    predicted, _, _ = _checked(table)
    icp = icp_rows(table)
    positions = predicted.copy()
    positions[icp] = bias.correct(predicted[icp])
    return _with_positions(table, positions, bias.to_json())


def _debias(predicted, true, split, icp, positions, model: str = DEFAULT_MODEL) -> AxisBias:
    """Corrects ``positions`` in place where ``icp``: the validation rows by the other
    fold's fit, the rest by the fit on all of them; returns that fit."""
    validation = icp & (split == "val")
    if validation.sum() < MIN_VALIDATION_PAIRS:
        raise InputError(
            f"{validation.sum()} validation pairs decided by ICP: at least "
            f"{MIN_VALIDATION_PAIRS} are needed (two folds of {MIN_PAIRS})"
        )
    bias = fit_bias(predicted[validation], true[validation], model)
    others = icp & (split != "val")
    positions[others] = bias.correct(predicted[others])
    rows = np.flatnonzero(validation)
    folds = np.arange(len(rows)) % 2  # alternate rows: both folds span the split's poses
    for fold in (0, 1):
        fitted_on, applied_to = rows[folds != fold], rows[folds == fold]
        positions[applied_to] = fit_bias(predicted[fitted_on], true[fitted_on], model).correct(
            predicted[applied_to]
        )
    return bias


def debiased_table(table: pa.Table, model: str = DEFAULT_MODEL) -> tuple[pa.Table, AxisBias]:
    """``table`` with its ICP rows corrected (the module's docstring says by which fit) and
    the whole validation fit in its metadata; returns it and that fit."""
    predicted, true, split = _checked(table)
    if not (split == "val").any():
        raise InputError("the predictions hold no validation rows to fit the bias on")
    positions = predicted.copy()
    bias = _debias(predicted, true, split, icp_rows(table), positions, model)
    return _with_positions(table, positions, bias.to_json()), bias


def debiased_by_group(
    table: pa.Table, groups: np.ndarray, model: str = DEFAULT_MODEL
) -> tuple[pa.Table, dict]:
    """``debiased_table`` within each group of rows (``groups``: one label per row, the
    receiver family of each pair): one fit per group, each from its own validation rows,
    since what SGBM senses of a receiver depends on its shape. Returns the table (every
    group's fit in its metadata) and the fits by group."""
    predicted, true, split = _checked(table)
    groups = np.asarray(groups, dtype=object)
    icp, positions, biases = icp_rows(table), predicted.copy(), {}
    for group in sorted(set(groups.tolist())):
        member = groups == group
        if not (member & (split == "val")).any():
            raise InputError(f"{group}: no validation rows to fit its bias on")
        try:
            biases[group] = _debias(predicted, true, split, icp & member, positions, model)
        except InputError as error:
            raise InputError(f"{group}: {error}") from None
    fits = json.dumps({group: asdict(bias) for group, bias in biases.items()})
    return _with_positions(table, positions, fits), biases


def family_of_rows(table: pa.Table, data: Path) -> np.ndarray:
    """Each prediction row's receiver family, from the dataset's manifest."""
    from stereo_lightning.dataset import Dataset

    manifest = Dataset(data).manifest(["sample_id", "receiver_family"]).to_pydict()
    family = dict(zip(manifest["sample_id"], manifest["receiver_family"], strict=True))
    ids = table.column("sample_id").to_pylist()
    missing = [i for i in ids if i not in family]
    if missing:
        raise DatasetError(f"{data}: no sample {missing[0]} of the predictions in its manifest")
    return np.array([family[i] or "" for i in ids], dtype=object)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.classical.bias"),
        description="Fit SGBM + ICP's systematic position error on a predictions file's "
        "validation rows and write the file with its ICP rows corrected.",
    )
    p.add_argument(
        "--predictions", type=Path, required=True,
        help="SGBM + ICP's or the hybrid's predictions, with validation rows (unless --fit-on)",
    )  # fmt: skip
    p.add_argument(
        "--fit-on", type=Path,
        help="fit on this file's validation rows instead (a clean run's) and correct every "
        "ICP row of --predictions with it (another run of the same camera: a shifted test "
        "set, a windowed SGBM)",
    )  # fmt: skip
    p.add_argument(
        "--by-family", type=Path, metavar="DATA",
        help="one fit per receiver family, each on its own validation rows (DATA: the "
        "dataset the predictions are of, whose manifest gives each pair's family)",
    )  # fmt: skip
    p.add_argument("--model", choices=MODELS, default=DEFAULT_MODEL,
                   help="the error as x, y, z and their squares per axis, or affine in each "
                   "axis's own estimate")  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="the corrected predictions to write")
    p.add_argument("--bias-out", type=Path,
                   help="also write the fit as JSON (AxisBias.from_json reads it: the live "
                   "hybrid's bias=)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return p


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    inputs = [args.predictions, args.fit_on, args.by_family]
    refuse_destructive_output(args.out, inputs)
    if args.bias_out is not None:
        refuse_destructive_output(args.bias_out, [*inputs, args.out], what="--bias-out")
    table = read_predictions_table(args.predictions)
    for path in (args.out, args.bias_out):
        if path is not None and path.exists() and not args.overwrite:
            raise InputError(f"{path} exists; pass --overwrite or another path")
    check_writable_folder(args.out.parent)
    if args.by_family is not None and args.fit_on is not None:
        raise InputError("--by-family fits on --predictions' own rows; not with --fit-on")
    if args.by_family is not None:
        table, biases = debiased_by_group(table, family_of_rows(table, args.by_family),
                                          args.model)  # fmt: skip
    elif args.fit_on is None:
        table, bias = debiased_table(table, args.model)
        biases = {"": bias}
    else:
        bias = fit_bias_from(read_predictions_table(args.fit_on), args.model)
        table = corrected_table(table, bias)
        biases = {"": bias}
    write_table(table, args.out)
    if args.bias_out is not None:
        args.bias_out.write_text(table.schema.metadata[METADATA_KEY].decode() + "\n")
    print(f"wrote {args.out}")
    for group, bias in biases.items():
        slopes = " / ".join(f"{100 * s:+.2f} %" for s in bias.slope)
        offsets = " / ".join(f"{100 * o:+.1f}" for o in bias.offset_m)
        model = "quadratic; own linear terms" if bias.quadratic is not None else "affine"
        print(f"  {group + ': ' if group else ''}bias x / y / z {slopes} of the estimate, "
              f"{offsets} cm ({model}; fitted on {bias.pairs} validation pairs)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

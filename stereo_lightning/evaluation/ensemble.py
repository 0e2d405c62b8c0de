"""``python -m stereo_lightning.evaluation.ensemble``: independently seeded models → one
prediction with an uncertainty.

    python -m stereo_lightning.evaluation.ensemble --predictions s0.parquet s1.parquet \\
        s2.parquet [s3 …] --out ensemble.parquet

The ensemble's position is the members' mean; its per-axis σ is the members' spread (the
standard deviation with Bessel's correction), and, where the members predict σ themselves,
the root of the spread's variance plus their mean variance (the law of total variance: what
the members disagree on and what each says it does not know). Attitudes are averaged as
rotations (the mean rotation matrix projected back onto a rotation). The output has the
columns every prediction file has, plus ``sigma_x_m``, ``sigma_y_m``, ``sigma_z_m``, so the
evaluation reports its calibration like a heteroscedastic head's. Members must predict the same
samples; a file of other samples is refused in one line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from stereo_lightning.console import program
from stereo_lightning.dataset import DatasetError
from stereo_lightning.dataset.atomic import write_table
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.evaluation.predictions import Predictions, predictions_table, read_predictions
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.rotations import ANGLES, euler_to_matrix, matrix_to_euler


def combine(members: list[Predictions]) -> dict[str, np.ndarray]:
    """Mean position, σ per axis and mean attitude of members over the same samples."""
    if len(members) < 2:
        raise DatasetError("an ensemble needs at least two members")
    ids = members[0].sample_ids
    for member in members[1:]:
        if not np.array_equal(member.sample_ids, ids):
            raise DatasetError(f"{member.label}: predicts other samples than {members[0].label}")
        if not np.allclose(member.true, members[0].true, atol=1e-3):
            raise DatasetError(f"{member.label}: other true positions than {members[0].label}")
    positions = np.stack([m.predicted for m in members])  # (M, N, 3)
    variance = positions.var(axis=0, ddof=1)
    if all(m.sigma is not None for m in members):
        variance = variance + np.mean([m.sigma**2 for m in members], axis=0)
    result = {
        "sample_ids": ids,
        "predicted": positions.mean(axis=0),
        "true": members[0].true,
        "sigma": np.sqrt(np.maximum(variance, 1e-12)),
    }
    if all(m.attitude_pred is not None for m in members):
        mean = np.mean([euler_to_matrix(m.attitude_pred) for m in members], axis=0)
        u, _, vt = np.linalg.svd(mean)  # the nearest rotation: U·diag(1, 1, det(U·Vᵀ))·Vᵀ
        scale = np.ones((len(mean), 3))
        scale[:, 2] = np.sign(np.linalg.det(u @ vt))
        projected = u @ (scale[:, :, None] * vt)
        result["attitude_pred"] = matrix_to_euler(projected)
        result["attitude_true"] = members[0].attitude_true
    return result


def write(result: dict, splits, path: Path, labels: list[str]) -> None:
    extra = {f"sigma_{a}_m": result["sigma"][:, k] for k, a in enumerate("xyz")}
    if "attitude_pred" in result:
        extra |= {f"{a}_pred": result["attitude_pred"][:, k] for k, a in enumerate(ANGLES)}
        if result["attitude_true"] is not None:
            extra |= {f"{a}_true": result["attitude_true"][:, k] for k, a in enumerate(ANGLES)}
    table = predictions_table(
        result["sample_ids"], result["predicted"], result["true"], splits, extra=extra,
        metadata={"stereo_lightning.model": f"ensemble of {', '.join(labels)}"},
    )  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    write_table(table, path)


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.evaluation.ensemble"),
        description=__doc__.split("\n\n")[0].strip(),
    )
    parser.add_argument("--predictions", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.overwrite:
        raise DatasetError(f"--out {args.out} exists; pass --overwrite or another --out")
    refuse_destructive_output(args.out, args.predictions)
    members = [read_predictions(p, p.stem) for p in args.predictions]
    result = combine(members)
    splits = pq.read_table(args.predictions[0], columns=["sample_id", "split"]).to_pydict()
    by_id = dict(zip(splits["sample_id"], splits["split"], strict=True))
    write(result, [by_id[i] for i in result["sample_ids"].tolist()], args.out,
          [m.label for m in members])  # fmt: skip
    print(f"wrote {args.out} ({len(members)} members, {len(result['sample_ids'])} samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

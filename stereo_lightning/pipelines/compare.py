"""`make compare`: checkpoints and SGBM + ICP on one split, scored in one report.

    stereo-lightning compare --data datasets/D [--split test] [--ckpts A.ckpt B.ckpt]
        [--out reports/evaluate/D]

Each checkpoint predicts the split through its own run's ``config.yaml`` (so a model is always
fed as it was trained), SGBM + ICP runs on the same split, and ``stereo-lightning evaluate``
compares every prediction file in ``<out>/report.md``. Each step is a public command run as a
child process (``stereo_lightning.pipelines.steps``), its output in ``<out>/logs/``. Without
checkpoints only SGBM + ICP is scored, and the command says so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset
from stereo_lightning.errors import InputError, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.steps import (
    REPO,
    check_run_checkpoints,
    classical_command,
    evaluate_command,
    predict_command,
    reported,
    run_config,
    run_step,
)

PROGRAM = "compare"
SGBM_LABEL = CLASSICAL_LABEL


class CompareError(InputError):
    """Bad input: the message is the one line printed."""


def label_of(checkpoint: Path) -> str:
    run = run_config(checkpoint).parent
    return f"{run.parent.name}/{run.name}"


def check(args) -> None:
    Dataset(args.data).manifest(["sample_id", "split"], split=args.split)  # one line if not
    refuse_destructive_output(args.out, [args.data, *args.ckpts], folder=True)
    check_run_checkpoints(args.ckpts)
    labels = [label_of(c) for c in args.ckpts]
    if len(set(labels)) != len(labels):
        raise CompareError(f"--ckpts: two checkpoints of one run: {labels}")


def compare(args) -> Path:
    out: Path = args.out
    log = out / "logs"
    predictions, labels = [], []
    for checkpoint in args.ckpts:
        label = label_of(checkpoint)
        path = out / f"{label.replace('/', '-')}.parquet"
        root_dir = out / "predict" / path.stem
        command = predict_command(checkpoint, args.data, args.split, path, root_dir, True)
        run_step(f"predict {label}", command, log / f"predict-{path.stem}.log", PROGRAM)
        predictions.append(path)
        labels.append(label)
    classical = out / "classical.parquet"
    command = classical_command(args.data, classical, split=args.split, overwrite=True)
    run_step("SGBM + ICP", command, log / "classical.log", PROGRAM)
    predictions.append(classical)
    labels.append(SGBM_LABEL)
    command = evaluate_command(args.data, out, list(zip(labels, predictions, strict=True)),
                               split=args.split)  # fmt: skip
    run_step("evaluate", command, log / "evaluate.log", PROGRAM)
    return out / "report.md"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.pipelines.compare"),
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--data", type=Path, required=True, help="the dataset folder")
    p.add_argument("--split", default="test")
    p.add_argument("--ckpts", type=Path, nargs="*", default=[], help="checkpoints to score")
    p.add_argument("--out", type=Path, help="report folder (default reports/evaluate/<data>)")
    return p


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    args.out = args.out or REPO / "reports" / "evaluate" / args.data.name
    check(args)
    if not args.ckpts:
        print(f"[{PROGRAM}] no --ckpts: only SGBM + ICP is scored", file=sys.stderr)
    return reported(PROGRAM, lambda: compare(args))


if __name__ == "__main__":
    sys.exit(main())

"""The estimator beyond the thesis, measured on the reproduction's test pairs.

    python -m stereo_lightning.pipelines.keypoints [--train-fraction 0.25] [--bench-out F]

Fits the stereo key-point model (docs/keypoints.md) on a fraction of the fitted-rig medium
set's train split, predicts its test split, runs SGBM + ICP on its own and started from the
key-point estimates (the hybrid: ``classical --start-from``), and scores all three with
``evaluate``: RMSE, median, p95 and attitude with 90 % bootstrap intervals, and which path
decided the hybrid's pairs. Every step is kept under runs/keypoints and reports/keypoints, so
a rerun (or the next session) continues where a kill stopped it. Each training fraction
has its own folder, reports/keypoints/train<fraction>/. ``make reproduce KEYPOINTS=1`` runs
the same steps (``keypoint_runs.run``) on the whole train split beside the thesis's rows, and
on the last frame of each test sequence.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from stereo_lightning.console import job_parser
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.keypoint_report import benchmark_records, format_tables
from stereo_lightning.pipelines.keypoint_runs import (
    ALTERNATES,
    DEFAULT_INPUT,
    DEFAULT_RANGE,
    FAMILIES,
    FINISH_RENDERS,
    INPUT_RENDERS,
    INPUT_SIZES,
    RANGES,
    run,
)
from stereo_lightning.pipelines.runs import SCALES, Settings, render
from stereo_lightning.pipelines.steps import REPO, job_done

PROGRAM = "keypoints"
# make gap's CNN on the same pairs (mirroring, 813 training pairs): a second learned start.
GAP_CNN_PREDICTIONS = (
    REPO / "reports" / "gap" / "predictions" / "fitted-rig-mirror-train0.2500.parquet"
)
# Each range's sequence set (--sequences): the last frames, each alone and tracked over them.
RANGE_SEQUENCES = {"12-20": "rnn-12-20-medium", "12-50": "rnn-12-50-medium"}


def sequence_config(range_m: str, input_size: str) -> str:
    """The render config of the range's sequences as the network of ``input_size`` sees them:
    at 640 × 360 the finish's render of them (validation and test frames, all that is scored)."""
    return RANGE_SEQUENCES[range_m] + ("" if input_size == DEFAULT_INPUT
                                       else FINISH_RENDERS[input_size])  # fmt: skip


def settings(
    out: Path, runs: Path, datasets: Path, workers: int, families=False, input_size=DEFAULT_INPUT,
    range_m: str = DEFAULT_RANGE,
) -> Settings:  # fmt: skip
    scale = replace(SCALES["medium"], pairs_config=RANGES[range_m])
    if families:
        scale = replace(scale, pairs_config=scale.pairs_config + FAMILIES,
                        keypoint_recipe=scale.keypoint_recipe + FAMILIES)  # fmt: skip
    scale = replace(scale, pairs_config=scale.pairs_config + INPUT_RENDERS[input_size])
    return Settings("medium", scale, None, out, runs, datasets, workers, program=PROGRAM)


def write_report(out: Path, result: dict) -> Path:
    fit_summary = result["fit"]
    lines = [
        "# The stereo key-point estimator and the hybrid, on the reproduction's test pairs",
        "",
        f"Data: `{result['data']}`. The key-point model trained on "
        f"{'all' if result['fraction'] == 1 else format(result['fraction'], 'g')} of "
        f"its train split{training_images_note(result)}, seeing each image at "
        f"{input_note(result)} (best epoch {fit_summary['best_epoch']}, "
        f"precision {fit_summary.get('precision')}); test: its test split, clean"
        f"{finish_note(result)}{sparse_note(result)}. Written by "
        "`python -m stereo_lightning.pipelines.keypoints` (`make keypoints`).",
        "",
        *format_tables(result),
    ]
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return out / "report.md"


def finish_note(result: dict) -> str:
    if not result.get("finish_size"):
        return ""
    width, height = result["finish_size"]
    return (f"; SGBM + ICP, alone and finishing the hybrid, on `{result['scored_on']}`, the "
            f"same poses rendered at {width} × {height}, where every row is scored")  # fmt: skip


def sparse_note(result: dict) -> str:
    k = result.get("sparse_within_sigmas")
    if k is None:
        return ""
    return (f"; the hybrid with the thin-cloud rule at K = {k:g} (`classical "
            f"--sparse-within-sigmas {k:g}`: a fit flagged only for its thin cloud answers "
            "where it lies within K of the key points' σ)")  # fmt: skip


def input_note(result: dict) -> str:
    width, height = result.get("input_size", INPUT_SIZES[DEFAULT_INPUT])
    return f"{width} × {height}"


def training_images_note(result: dict) -> str:
    config, other = result.get("train_degradations"), result.get("train_alternate")
    note = "" if config is None else f", each training pair degraded per sample by `{config}`"
    if other:
        note += f", each training pair's image drawn half the time from a {other} render"
    return note


def refuse_what_is_not_rendered(parser: argparse.ArgumentParser, args) -> None:
    """Stop with the usage error where the options ask for a set no render config makes."""
    if not 0 < args.train_fraction <= 1:
        parser.error(f"--train-fraction must lie in (0, 1], got {args.train_fraction}")
    if args.train_alternate and (args.families or args.input != DEFAULT_INPUT):
        parser.error(f"--train-alternate {args.train_alternate} is rendered for the native "
                     "A-10 set only; drop --families and --input")  # fmt: skip
    if args.range != DEFAULT_RANGE and (args.families or args.train_alternate):
        parser.error(f"--range {args.range} has no three-family or Cycles render; drop "
                     "--families and --train-alternate")  # fmt: skip
    if args.families and args.input != DEFAULT_INPUT:
        parser.error(f"--input {args.input} has no three-family render; drop --families or it")
    config = sequence_config(args.range, args.input)
    if args.sequences and not (REPO / "configs" / "render" / f"{config}.yaml").is_file():
        parser.error(f"--sequences with --input {args.input}: no render config "
                     f"configs/render/{config}.yaml to show the network the sequences at "
                     "that size; drop one")  # fmt: skip
    if args.finish is not None and args.finish == args.input:
        parser.error(f"--finish {args.finish}: the network's own input size; pick the other")
    if args.sparse_within_sigmas is not None and not args.sparse_within_sigmas > 0:
        parser.error(f"--sparse-within-sigmas must be positive, got {args.sparse_within_sigmas}")
    if args.train_degradations is not None and not args.train_degradations.is_file():
        parser.error(f"--train-degradations {args.train_degradations}: no such file")


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = job_parser("stereo_lightning.pipelines.keypoints", __doc__)
    parser.add_argument("--train-fraction", type=float, default=0.25)
    parser.add_argument("--families", action="store_true",
                        help="train and score on the medium plan with three receiver families "
                        "(reports/keypoints/families/, per-family rows)")  # fmt: skip
    parser.add_argument("--range", choices=sorted(RANGES), default=DEFAULT_RANGE,
                        help="the pair set's range rules: 12-50 trains and scores on the "
                        "thesis's 12-50 m plan at the medium size (reports/keypoints/range12-50/, "
                        "scored per range band)")  # fmt: skip
    parser.add_argument("--sequences", action="store_true",
                        help="also score the range's sequence set (RANGE_SEQUENCES) on the last "
                        "frame of each test sequence, each frame alone and tracked")  # fmt: skip
    parser.add_argument("--train-degradations", type=Path,
                        help="a degradation config drawn per training pair, e.g. "
                        "configs/degrade/randomise.yaml (reports/keypoints/randomised/)",
                        )  # fmt: skip
    parser.add_argument("--input", choices=sorted(INPUT_SIZES), default=DEFAULT_INPUT,
                        help="the network's input (W x H); 640x360 trains on the same poses "
                        "rendered at 640x360 (reports/keypoints/input640x360/)")  # fmt: skip
    parser.add_argument("--train-alternate", choices=sorted(ALTERNATES),
                        help="half the training images (drawn per pair) from this render of "
                        "the same poses (reports/keypoints/with-cycles/)")  # fmt: skip
    parser.add_argument("--finish", choices=sorted(INPUT_SIZES),
                        help="SGBM + ICP (alone and finishing the hybrid) on the same poses "
                        "rendered at this size; the network is the --input one, reused "
                        "(reports/keypoints/…/finish640x360/)")  # fmt: skip
    parser.add_argument("--sparse-within-sigmas", type=float, metavar="K",
                        help="the pairs' hybrid with the opt-in thin-cloud rule (classical "
                        "--sparse-within-sigmas K), scored in a folder of its own "
                        "(…/sparse<K>/); the fit is reused")  # fmt: skip
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "keypoints")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "keypoints")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--workers", type=int, default=2, help="render processes")
    parser.add_argument("--bench-out", type=Path, help="merge the figures into this")
    parser.add_argument("--cnn-predictions", type=Path, default=GAP_CNN_PREDICTIONS,
                        help="a CNN's test predictions, a second start for the hybrid (skipped "
                        "when missing)")  # fmt: skip
    args = parser.parse_args(argv)
    refuse_what_is_not_rendered(parser, args)
    started = time.perf_counter()
    variant = [*([f"range{args.range}"] if args.range != DEFAULT_RANGE else []),
               *(["families"] if args.families else []),
               *(["randomised"] if args.train_degradations else []),
               *([f"input{args.input}"] if args.input != DEFAULT_INPUT else []),
               *([f"with-{args.train_alternate}"] if args.train_alternate else [])]  # fmt: skip
    # The finish and the sparse rule change what is scored, not what is trained: the fit is
    # the variant's own.
    scoring = [
        *([f"finish{args.finish}"] if args.finish else []),
        *([f"sparse{args.sparse_within_sigmas:g}"] if args.sparse_within_sigmas else []),
    ]
    folder = args.out.joinpath(*variant, *scoring)
    # One folder per training size: each keeps its own predictions, evaluation and report.
    out = folder / f"train{args.train_fraction:g}"
    runs = args.runs.joinpath(*variant)
    refuse_destructive_output(out, folder=True)  # the report folder, before any step
    s = settings(out, runs, args.datasets, args.workers, args.families, args.input, args.range)
    # make gap's CNN saw the native A-10 set only: no second start on another set.
    native = (not args.families and args.input == DEFAULT_INPUT and args.finish is None
              and args.range == DEFAULT_RANGE)  # fmt: skip
    cnn = args.cnn_predictions if native else None
    sequences = render(s, sequence_config(args.range, args.input), None) if args.sequences else None
    result = run(s, args.train_fraction, cnn, sequences,
                 train_degradations=args.train_degradations, input_size=args.input,
                 train_alternate=args.train_alternate, finish=args.finish,
                 sparse_within_sigmas=args.sparse_within_sigmas)  # fmt: skip
    report = write_report(out, result)
    return job_done(PROGRAM, started, report, args.bench_out, lambda: benchmark_records(result))


if __name__ == "__main__":
    sys.exit(main())

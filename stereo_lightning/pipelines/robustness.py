"""`make robustness`: how each model's error grows as the images degrade.

    python -m stereo_lightning.pipelines.robustness --data datasets/CLEAN [--ckpts A.ckpt B.ckpt]
        [--labels a b] [--split test] [--limit N] [--sweeps configs/robustness/sweeps.yaml]
        [--out reports/robustness/CLEAN] [--work datasets/robustness/CLEAN] [--workers 2]

For every degradation of the sweeps config and every level of it, the split is degraded from
the clean renders (``stereo_lightning.studio.degrade --split``), every checkpoint predicts it
(the training CLI's ``predict`` with the run's own config) and SGBM + ICP runs on it; the clean
split is level 0. The report (``report.md``, ``report.json`` and one PNG per degradation: RMSE
against level, one line per model) gives each model's RMSE, median and p95 at every level and
the level at which its RMSE first reaches twice its clean value (interpolated linearly between
the two levels around the crossing).

Every step is a public command run as a child process (``stereo_lightning.pipelines.steps``),
and a step whose output exists is skipped: a degraded level is complete when its card exists
(the degrade command writes it last), a prediction when its file exists. Rerunning after a
kill continues.
A level's folder is named by a hash of what it depends on (the clean set, split, limit, step
and the degradation code) and a prediction's by its checkpoint's path, size and time, so a
changed sweep, a fixed degradation or a retrained checkpoint is never served from a stale copy.
A degradation the clean set cannot take (haze without the depth pass) is listed as skipped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stereo_lightning.classical.bias import AxisBias, fit_bias_from
from stereo_lightning.console import program
from stereo_lightning.errors import InputError, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.robustness_report import contact_sheet, plot_sweep, write_report
from stereo_lightning.pipelines.robustness_steps import (
    PROGRAM,
    SGBM_LABEL,
    Settings,
    can_be_told_the_rig,  # noqa: F401 - the job's public names stay importable from here
    check_inputs,
    check_rendered_set,
    checkpoint_label,
    classical_predictions,
    degraded_level,
    hybrid_labels,
    hybrid_predictions,
    level_samples,
    model_predictions,
    rendered_section,
)
from stereo_lightning.pipelines.robustness_sweeps import (
    RobustnessError,
    Sweep,
    doubling_level,
    load_sweeps,
)
from stereo_lightning.pipelines.scoring import scores
from stereo_lightning.pipelines.steps import REPO, reported

DEFAULT_SWEEPS = REPO / "configs" / "robustness" / "sweeps.yaml"


# -- the whole job -------------------------------------------------------------------------------
def robustness(s: Settings, sweeps: list[Sweep], command: str) -> dict:
    inputs = check_inputs(s)
    card = inputs["card"]
    for data in s.rendered:
        check_rendered_set(s, card, data)
    sequences = card.get("kind") == "sequence" or card.get("frames_per_sequence", 1) > 1
    labels = [*s.models, SGBM_LABEL, *[h for m in s.hybrid_from for h in hybrid_labels(s, m)]]

    def predictions_for(data: Path) -> dict[str, Path]:
        found = {m: model_predictions(s, m, c, data) for m, c in s.models.items()}
        found[SGBM_LABEL] = classical_predictions(s, data, sequences)
        for m in s.hybrid_from:
            found.update(hybrid_predictions(s, data, sequences, m, found[m]))
        return found

    clean = predictions_for(s.data)
    first_level = None
    sheet_rows: dict[str, list[Path]] = {}
    result = {"command": command, "data": str(s.data), "split": s.split, "limit": s.limit,
              "models": labels, "sweeps": {}, "skipped": {}}  # fmt: skip
    for sweep in sweeps:
        if sweep.kind == "haze" and not inputs["has_depth"]:
            result["skipped"]["haze"] = "the clean set has no depth pass (render.depth: true)"
            continue
        indices = range(1, len(sweep.values) + 1)
        levels = [degraded_level(s, card, sweep, i) for i in indices]
        first_level = first_level or levels[0]
        sheet_rows[sweep.label] = levels
        samples = level_samples(levels[0])  # the clean level is scored on the same samples
        per_level = [clean, *[predictions_for(level) for level in levels]]
        metrics = {m: [scores(p[m], s.split, samples) for p in per_level] for m in labels}
        rmse = {m: [row["rmse_m"] for row in metrics[m]] for m in labels}
        result["sweeps"][sweep.label] = {
            "parameter": sweep.parameter,
            "unit": sweep.unit,
            "none": sweep.none,
            "values": list(sweep.values),
            "fixed": dict(sweep.fixed),
            "rmse_m": rmse,
            "metrics": {
                m: [{k: row[k] for k in ("count", "rmse_m", "median_m", "p95_m")} for row in rows]
                for m, rows in metrics.items()
            },
            "doubles_at": {m: doubling_level(sweep, rmse[m]) for m in labels},
        }
        plot_sweep(sweep, rmse, s.out / f"{sweep.label}.png")
    if s.rendered:
        result["rendered"] = [rendered_section(s, data, clean) for data in s.rendered]
    result["samples"] = len(level_samples(first_level)) if first_level else 0
    if sheet_rows:
        contact_sheet(s.data, sheet_rows, s.out / "contact_sheet.png")
    write_report(s, result)
    return result


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.pipelines.robustness"),
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--data", type=Path, required=True, help="the clean dataset")
    p.add_argument("--ckpts", type=Path, nargs="*", default=[], help="checkpoints to sweep")
    p.add_argument("--labels", nargs="*", help="one name per checkpoint (default: run names)")
    p.add_argument("--split", default="test")
    p.add_argument("--limit", type=int, help="only the first N samples of the split")
    p.add_argument("--sweeps", type=Path, default=DEFAULT_SWEEPS)
    p.add_argument("--out", type=Path, help="report folder (default reports/robustness/<data>)")
    p.add_argument("--work", type=Path, help="degraded copies (default datasets/robustness/<data>)")
    p.add_argument("--workers", type=int, default=2, help="degrade processes")
    p.add_argument(
        "--rendered-data",
        type=Path,
        nargs="*",
        default=[],
        help="the same poses rendered again (another engine, a drifted rig: camera.right_error, "
        "varied ground or light): every model and SGBM + ICP are scored on each; on a drifted "
        "rig SGBM + ICP is also told the true one",
    )
    p.add_argument(
        "--hybrid-from",
        nargs="*",
        default=[],
        help="labels of --ckpts whose estimates also start SGBM + ICP (the hybrid, "
        "classical --start-from), scored as one more row at every level",
    )
    p.add_argument(
        "--hybrid-trust-sigma-m",
        type=float,
        help="the hybrids trust a vouched-for estimate only within this σ length (metres; "
        "classical --trust-sigma-m)",
    )
    p.add_argument(
        "--hybrid-bias-from",
        type=Path,
        help="a clean hybrid's predictions with validation rows (make keypoints's): ICP's "
        "bias fitted there (classical.bias) is taken off each hybrid, one more row each",
    )
    return p


def bias_from_file(path: Path) -> AxisBias:
    from stereo_lightning.evaluation.predictions import read_predictions_table

    try:
        return fit_bias_from(read_predictions_table(path))
    except InputError as error:
        raise RobustnessError(f"--hybrid-bias-from: {error}") from None


def settings_from(args) -> Settings:
    labels = args.labels or [checkpoint_label(c) for c in args.ckpts]
    if len(labels) != len(args.ckpts):
        raise RobustnessError(f"--labels: {len(labels)} given for {len(args.ckpts)} checkpoints")
    if len(set(labels)) != len(labels) or SGBM_LABEL in labels:
        raise RobustnessError(f"--labels: must be distinct and not {SGBM_LABEL!r}: {labels}")
    if args.limit is not None and args.limit < 1:
        raise RobustnessError(f"--limit: must be >= 1, got {args.limit}")
    if args.hybrid_trust_sigma_m is not None and not args.hybrid_trust_sigma_m > 0:
        raise RobustnessError(f"--hybrid-trust-sigma-m: must be positive, got "
                              f"{args.hybrid_trust_sigma_m}")  # fmt: skip
    unknown = [m for m in args.hybrid_from if m not in labels]
    if unknown:
        raise RobustnessError(f"--hybrid-from: {unknown[0]!r} is not one of --labels {labels}")
    bias = None
    if args.hybrid_bias_from is not None:
        if not args.hybrid_from:
            raise RobustnessError("--hybrid-bias-from needs --hybrid-from (it is the hybrid's)")
        bias = bias_from_file(args.hybrid_bias_from)
    name = args.data.name
    return Settings(
        data=args.data,
        split=args.split,
        limit=args.limit,
        models=dict(zip(labels, args.ckpts, strict=True)),
        out=args.out or REPO / "reports" / "robustness" / name,
        work=args.work or REPO / "datasets" / "robustness" / name,
        workers=args.workers,
        rendered=tuple(args.rendered_data),
        hybrid_from=tuple(args.hybrid_from),
        hybrid_trust_sigma_m=args.hybrid_trust_sigma_m,
        hybrid_bias=bias,
    )


@exit_on_input_error  # ours, and the dataset readers' and degrade's
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    command = " ".join([program("python -m stereo_lightning.pipelines.robustness"), *argv])
    s = settings_from(args)
    refuse_destructive_output(s.out, [s.data, *s.models.values()], folder=True)
    sweeps = load_sweeps(args.sweeps)

    def job() -> Path:
        robustness(s, sweeps, command)
        return s.out / "report.md"

    return reported(PROGRAM, job)


if __name__ == "__main__":
    sys.exit(main())

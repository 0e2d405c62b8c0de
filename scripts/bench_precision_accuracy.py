"""Does bf16 training cost accuracy? YOLO fits to convergence at fp32 and at bf16, several seeds
each, on the same data; bf16 costs nothing when the two precisions' mean validation RMSEs
differ by less than their seed-to-seed noise says they could by chance.

    .venv/bin/python scripts/bench_precision_accuracy.py \
        [--data datasets/cnn-12-20-bg-rot-boom-medium] [--fraction 0.25] [--seeds 0 1 2] \
        [--epochs 40] [--patience 10] [--out benchmarks.json]

Each fit is `make reproduce`'s learning-curve fit (its YOLO config and the mirroring recipe, on
``--fraction`` of its train split, the same validation split, early stopping after
``--patience`` epochs without a better validation RMSE, at most ``--epochs``), with
``--trainer.precision`` and ``--seed_everything`` set explicitly; the seed draws the initial
weights, the batch order and the mirroring, never the data. Fits run in fixed folders under
runs/precision-check/ and continue from their last checkpoint, so a killed check continues
where it stopped when rerun. The figure of merit is each fit's best validation RMSE; the
report (reports/precision-check/report.md, report.json) gives both precisions' mean and seed
standard deviation, the difference of the means and its standard error.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.machine.benchrecord import emit, record, skipped  # noqa: E402
from stereo_lightning.machine.hardware import cpu_model, emulation_reason  # noqa: E402
from stereo_lightning.pipelines.reproduce import (  # noqa: E402
    SCALES,
    TIMINGS,
    Settings,
    fit,
    run_summary,
)

RECIPE = "yolo"  # configs/train/model/yolo.yaml
PRECISIONS = {"fp32": "32-true", "bf16": "bf16-mixed"}


def settings(runs: Path, out: Path, patience: int) -> Settings:
    from dataclasses import replace

    scale = replace(SCALES["medium"], patience_epochs=patience)
    return Settings("medium", scale, None, out, runs, REPO / "datasets", 2)


def precision_fit(s: Settings, data: Path, label: str, seed: int, args) -> dict:
    extra = ["--data.init_args.mirror", "true"]
    extra += ["--data.init_args.train_fraction", repr(args.fraction)]
    extra += ["--trainer.precision", PRECISIONS[label], "--seed_everything", str(seed)]
    extra += ["--trainer.enable_progress_bar", "false"]
    name = f"{label}-seed{seed}"
    run_dir = fit(s, name, RECIPE, data, args.epochs, extra)
    summary = run_summary(run_dir)
    timings = s.out / TIMINGS  # every invocation's seconds, also those of an earlier one
    recorded = json.loads(timings.read_text()) if timings.exists() else {}
    summary["fit_s"] = recorded.get(f"train {name}")
    return summary


def compare(results: dict[str, list[dict]]) -> dict:
    """Means and seed standard deviations of the best validation RMSE per precision, and the
    difference of the means in units of its standard error."""
    stats = {}
    for label, fits in results.items():
        values = [f["best_val_rmse_m"] for f in fits]
        stats[label] = {
            "seeds": len(values),
            "mean_m": statistics.fmean(values),
            "std_m": statistics.stdev(values) if len(values) > 1 else None,
            "values_m": values,
        }
    difference = stats["bf16"]["mean_m"] - stats["fp32"]["mean_m"]
    spreads = [stats[k]["std_m"] for k in stats]
    error = (
        math.sqrt(sum(sd**2 / stats[k]["seeds"] for k, sd in zip(stats, spreads, strict=True)))
        if None not in spreads
        else None
    )
    return {
        **stats,
        "bf16_minus_fp32_m": difference,
        "standard_error_m": error,
        "difference_in_standard_errors": difference / error if error else None,
        # Two standard errors: what seed noise alone exceeds about one time in twenty.
        "within_noise": abs(difference) <= 2 * error if error else None,
    }


def write_report(out: Path, results: dict, verdict: dict, args, command: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(
        json.dumps({"command": command, "fits": results, "comparison": verdict}, indent=2) + "\n"
    )
    lines = [
        "# Does bf16 training cost accuracy?",
        "",
        f"`{command}` on {cpu_model()}: the YOLO-inspired CNN with mirroring, on "
        f"{args.fraction:g} of the train split of {args.data.name}, early stopping after "
        f"{args.patience} epochs without improvement (at most {args.epochs}).",
        "",
        "Fit minutes are wall time of the invocation that finished a fit (a killed one is not "
        "counted); other jobs may "
        "have shared the cores, so they are no speed figure (`scripts/bench_training.py` is).",
        "",
        "| precision | seed | best val RMSE cm | best epoch | fit min |",
        "|---|---|---|---|---|",
    ]
    for label, fits in results.items():
        for seed, f in zip(args.seeds, fits, strict=False):
            minutes = "—" if f.get("fit_s") is None else f"{f['fit_s'] / 60:.1f}"
            lines.append(
                f"| {label} | {seed} | {100 * f['best_val_rmse_m']:.1f} | {f['best_epoch']} "
                f"| {minutes} |"
            )
    lines.append("")
    for label in PRECISIONS:
        st = verdict[label]
        spread = "—" if st["std_m"] is None else f"{100 * st['std_m']:.1f}"
        lines.append(f"- {label}: mean {100 * st['mean_m']:.1f} cm, seed std {spread} cm")
    if verdict["standard_error_m"]:
        lines.append(
            f"- bf16 − fp32: {100 * verdict['bf16_minus_fp32_m']:+.1f} cm, "
            f"{verdict['difference_in_standard_errors']:+.2f} standard errors "
            f"({100 * verdict['standard_error_m']:.1f} cm): "
            + ("within seed noise." if verdict["within_noise"] else "beyond seed noise.")
        )
    (out / "report.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=REPO / "datasets/cnn-12-20-bg-rot-boom-medium")
    parser.add_argument("--fraction", type=float, default=0.25, help="of the train split")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--epochs", type=int, default=40, help="at most")
    parser.add_argument("--patience", type=int, default=10, help="early stopping, epochs")
    parser.add_argument("--runs", type=Path, default=REPO / "runs/precision-check")
    parser.add_argument("--report", type=Path, default=REPO / "reports/precision-check")
    parser.add_argument("--out", type=Path, help="benchmarks.json to merge the records into")
    args = parser.parse_args(argv)
    if len(args.seeds) < 2:
        parser.error("--seeds needs at least two seeds: the noise is measured between them")
    if not (args.data / "dataset.json").exists():
        print(f"error: {args.data} holds no dataset (run `make reproduce` first)", file=sys.stderr)
        return 2
    command = "python scripts/bench_precision_accuracy.py " + " ".join(argv or sys.argv[1:])
    emulated = emulation_reason("bf16")
    if emulated:  # hours of emulated bf16 training would answer nothing about native bf16
        names = ["precision_check_bf16_minus_fp32_val_rmse_m"]
        emit([skipped(name, "m", emulated, command) for name in names], args.out)
        print(f"skipped: {emulated}")
        return 0
    s = settings(args.runs, args.report, args.patience)
    started = time.perf_counter()
    results: dict[str, list[dict]] = {label: [] for label in PRECISIONS}
    for seed in args.seeds:  # seed by seed, so that a partial check compares like with like
        for label in PRECISIONS:
            results[label].append(precision_fit(s, args.data, label, seed, args))
    verdict = compare(results)
    write_report(args.report, results, verdict, args, command)
    records = [
        record(f"precision_check_val_rmse_{label}_mean_m", verdict[label]["mean_m"], "m",
               command, PRECISIONS[label])
        for label in PRECISIONS
    ] + [
        record(f"precision_check_val_rmse_{label}_seed_std_m", verdict[label]["std_m"], "m",
               command, PRECISIONS[label])
        for label in PRECISIONS
    ] + [
        record("precision_check_bf16_minus_fp32_val_rmse_m", verdict["bf16_minus_fp32_m"], "m",
               command),
        record("precision_check_difference_standard_errors",
               verdict["difference_in_standard_errors"], "1", command),
    ]  # fmt: skip
    emit(records, args.out)
    print(f"done in {(time.perf_counter() - started) / 60:.0f} min: {args.report / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

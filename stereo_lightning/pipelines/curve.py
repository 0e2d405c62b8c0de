"""The CNN's learning curve at five sizes, fit to bear an extrapolation to the thesis's size.

    python -m stereo_lightning.pipelines.curve [--bench-out benchmarks.json]

The thesis's YOLO-inspired CNN with mirroring on the fitted-rig medium set, at 1/16, 1/8, 1/4,
1/2 and all of its train split, two training seeds at the three smallest sizes, early stopping
as ``make reproduce`` (10 epochs of patience) under an epoch cap of 100, which a fit that
converges does not reach (the report gives every fit's best epoch and says where a cap bound).
The power law RMSE ≈ a·n^b is fitted through each size's mean RMSE over its seeds; its
exponent and the training-set size at which it reaches the thesis's 8.36 cm get 90 %
bootstrap intervals over the test pairs and the seeds (``seeded_curve_interval``). Writes
``reports/curve/report.md``, ``report.json`` and ``learning_curve.png``; with ``--bench-out``,
``reproduce_learning_curve_exponent`` (``_low``, ``_high``) and
``reproduce_thesis_size_pairs_needed`` (``_low``, ``_high``).

The CNN-LSTM at three sizes beside it: make reproduce's recipe (transfer-train with the
frozen warm-up) on 1/4, 1/2 and all of the fitted-rig medium sequences' train split, each
started from the whole-split CNN above, so that only the sequences' count moves; an epoch
cap of 30 (an epoch of the CNN-LSTM costs several of the CNN's), whose binding the report
says, and RMSE ≈ a·n^b through the three with the same intervals.

The fits live in runs/gap under make gap's names (``fitted-rig-mirror-train<fraction>``, a
second seed with ``-seed1``): the same recipe, seed and data, so the gap's 1/4 and whole-split
fits are the curve's too and neither job trains them twice. Every step is resumable: rerun the
same command after a kill.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from stereo_lightning.console import job_parser
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.evaluation.thesis import TRAINING_PAIRS, TRAINING_SEQUENCES
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.formatting import POOLED_TO_EUCLIDEAN, THESIS_M, cm, pooled_sentence
from stereo_lightning.pipelines.runs import (
    LSTM_MAX_EPOCHS,
    RECIPES,
    SCALES,
    Settings,
    best_checkpoint,
    fit,
    lstm_fit_name,
    predict,
    render,
    run_summary,
    split_size,
)
from stereo_lightning.pipelines.scoring import fit_learning_curve
from stereo_lightning.pipelines.steps import REPO, emit_records, job_done

PROGRAM = "curve"
FRACTIONS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0)
SECOND_SEED_BELOW = 0.3  # the three smallest sizes get a second training seed
MAX_EPOCHS = 100
NAME = "fitted-rig-mirror"  # make gap's variant: the fitted rig, mirroring
LSTM_FRACTIONS = (1 / 4, 1 / 2, 1.0)


def fit_name(fraction: float, seed: int) -> str:
    return f"{NAME}-train{fraction:.4f}" + ("" if seed == 0 else f"-seed{seed}")


def seeds_for(fraction: float) -> tuple[int, ...]:
    return (0, 1) if fraction < SECOND_SEED_BELOW else (0,)


def run_curve(s: Settings, fractions=FRACTIONS) -> dict:
    """Fit and predict every size and seed (skipping what exists); the curve and its
    intervals from the test predictions."""
    from stereo_lightning.evaluation.bootstrap import seeded_curve_interval
    from stereo_lightning.evaluation.predictions import error_distances

    pairs = render(s, s.scale.pairs_config, s.scale.pairs_count)
    train_pairs = split_size(pairs, "train")
    rows, distances = [], []
    for fraction in fractions:
        per_seed = []
        for seed in seeds_for(fraction):
            name = fit_name(fraction, seed)
            extra = [*RECIPES["mirror"][1], "--data.init_args.train_fraction", repr(fraction)]
            extra += [] if seed == 0 else ["--seed_everything", str(seed)]
            run_dir = fit(s, name, s.scale.cnn_recipe, pairs, MAX_EPOCHS, extra)
            predictions = predict(s, name, run_dir)
            errors = error_distances(predictions, "test")
            summary = run_summary(run_dir)
            per_seed.append(errors)
            rows.append({"fraction": fraction, "seed": seed,
                         "pairs": max(1, round(train_pairs * fraction)),
                         "rmse_m": float(np.sqrt(np.mean(errors**2))),
                         "median_m": float(np.median(errors)),
                         "best_epoch": summary["best_epoch"],
                         "epochs_cap": epoch_cap(run_dir)})  # fmt: skip
        distances.append(per_seed)
    sizes = [max(1, round(train_pairs * f)) for f in fractions]
    means = [float(np.mean([r["rmse_m"] for r in rows if r["fraction"] == f])) for f in fractions]
    curve = fit_learning_curve(list(zip(sizes, means, strict=True)), THESIS_M["yolo"])
    found = seeded_curve_interval(sizes, distances, THESIS_M["yolo"])
    curve["interval"] = {key: [float(v) for v in value] for key, value in found.items()}
    pooled = POOLED_TO_EUCLIDEAN * THESIS_M["yolo"]
    curve["pooled"] = {
        "target_m": pooled,
        "size_at_target": fit_learning_curve(list(zip(sizes, means, strict=True)),
                                             pooled)["size_at_target"],
        "interval": [float(v) for v in
                     seeded_curve_interval(sizes, distances, pooled)["size_at_target"]],
    }  # fmt: skip
    return {"data": pairs.name, "train_pairs": train_pairs, "rows": rows,
            "points": list(zip(sizes, means, strict=True)), **curve}  # fmt: skip


def run_lstm_curve(s: Settings, fractions=LSTM_FRACTIONS) -> dict:
    """The CNN-LSTM on ``fractions`` of the sequences' train split, each from the whole-split
    CNN of run_curve (fitted first); one seed per size."""
    from stereo_lightning.evaluation.bootstrap import curve_interval, interval
    from stereo_lightning.evaluation.predictions import error_distances

    sequences = render(s, s.scale.sequences_config, s.scale.sequences_count)
    train_sequences = split_size(sequences, "train")
    cnn = best_checkpoint(s.runs / fit_name(1.0, 0) / "run")
    rows, distances = [], []
    for fraction in fractions:
        name = lstm_fit_name(NAME, fraction, cnn_fraction=1.0)  # make gap's name for it too
        extra = ["--model.init_args.cnn_checkpoint", str(cnn), *s.scale.rnn_extra,
                 "--data.init_args.train_fraction", repr(fraction)]  # fmt: skip
        run_dir = fit(s, name, s.scale.rnn_recipe, sequences, LSTM_MAX_EPOCHS, extra)
        errors = error_distances(predict(s, name, run_dir), "test")
        distances.append(errors)
        low, high = interval(errors, "rmse")
        rows.append({"fraction": fraction, "seed": 0,
                     "pairs": max(1, round(train_sequences * fraction)),  # sequences here
                     "rmse_m": float(np.sqrt(np.mean(errors**2))), "rmse_interval_m": [low, high],
                     "median_m": float(np.median(errors)),
                     "best_epoch": run_summary(run_dir)["best_epoch"],
                     "epochs_cap": epoch_cap(run_dir)})  # fmt: skip
    sizes = [r["pairs"] for r in rows]
    points = [(r["pairs"], r["rmse_m"]) for r in rows]
    curve = fit_learning_curve(points, THESIS_M["cnn_lstm"])
    found = curve_interval(sizes, distances, THESIS_M["cnn_lstm"])
    curve["interval"] = {key: [float(v) for v in value] for key, value in found.items()}
    pooled = POOLED_TO_EUCLIDEAN * THESIS_M["cnn_lstm"]
    curve["pooled"] = {
        "target_m": pooled,
        "size_at_target": fit_learning_curve(points, pooled)["size_at_target"],
        "interval": [float(v) for v in curve_interval(sizes, distances, pooled)["size_at_target"]],
    }
    return {"data": sequences.name, "train_sequences": train_sequences, "rows": rows,
            "points": points, **curve}  # fmt: skip


def epoch_cap(run_dir: Path) -> int | None:
    """The max_epochs the fit ran under (make gap's fits: 40; the curve's own: 100)."""
    import yaml

    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    return (config.get("trainer") or {}).get("max_epochs")


def format_report(result: dict) -> str:
    lines = [
        "# The CNN's learning curve at five sizes",
        "",
        f"The YOLO-inspired CNN with mirroring on `{result['data']}` (the fitted 70° rig), "
        f"{result['train_pairs']:,} training pairs in all, scored on its test split. Written "
        "by `python -m stereo_lightning.pipelines.curve` (`make curve`).",
        "",
        *fits_table(result["rows"], "training pairs"),
        *curve_sentence(result, THESIS_M["yolo"], "training pairs", TRAINING_PAIRS),
        "",
        "![learning curve](learning_curve.png)",
    ]
    lstm = result.get("cnn_lstm")
    if lstm:
        lines += [
            "",
            "## The CNN-LSTM at three sizes",
            "",
            f"Transfer-train (make reproduce's recipe) on `{lstm['data']}`, "
            f"{lstm['train_sequences']:,} training sequences in all, each fit started from the "
            "whole-split CNN above; scored on the last frame of each test sequence.",
            "",
            *fits_table(lstm["rows"], "training sequences"),
            *curve_sentence(lstm, THESIS_M["cnn_lstm"], "training sequences", TRAINING_SEQUENCES),
        ]
    else:
        lines += ["", "The CNN-LSTM's three sizes are not fitted yet: rerun `make curve` to "
                  "continue them (this report is written again when they are)."]  # fmt: skip
    return "\n".join(lines) + "\n"


def fits_table(rows: list[dict], size: str) -> list[str]:
    lines = [f"| {size} | seed | test RMSE cm | median cm | best epoch | epoch cap |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for row in rows:
        bound = row["epochs_cap"] is not None and row["best_epoch"] >= row["epochs_cap"] - 1
        epoch = f"{row['best_epoch']}{' (the cap bound)' if bound else ''}"
        lines.append(f"| {row['pairs']:,} | {row['seed']} | {cm(row['rmse_m'])} | "
                     f"{cm(row['median_m'])} | {epoch} | {row['epochs_cap']} |")  # fmt: skip
    return lines


def curve_sentence(result: dict, target_m: float, unit: str, thesis_size: int) -> list[str]:
    if result["exponent"] is None:
        return []
    (low, high), (near, far) = (result["interval"][k] for k in ("exponent", "size_at_target"))
    reach = result["size_at_target"]
    reach_text = f"{reach:,.0f}" if reach else "never (the curve does not fall)"
    return [
        "",
        f"RMSE ∝ n^**{result['exponent']:.2f}** [{low:.2f}, {high:.2f}] through each size's "
        f"mean over its seeds; the thesis's {100 * target_m:.2f} cm at {reach_text} {unit} "
        f"[{near:,.0f}, {far:,.0f}] (the thesis trained on {thesis_size:,}). Intervals: 90 % "
        "bootstrap over the test pairs and the seeds.",
        *pooled_sentence(result.get("pooled"), unit, thesis_size),
    ]


def plot(result: dict, path: Path) -> None:
    """Test RMSE against training-set size on log axes: the CNN's, and beside it the
    CNN-LSTM's where make curve fitted it, each with its power law and the thesis's figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    panels = [(result, "yolo", "YOLO-inspired CNN", "training pairs")]
    if result.get("cnn_lstm"):
        panels.append((result["cnn_lstm"], "cnn_lstm", "CNN-LSTM (transfer-train)",
                       "training sequences"))  # fmt: skip
    figure, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for (found, key, title, size), ax in zip(panels, axes[0], strict=True):
        _curve_panel(ax, found, THESIS_M[key], title, size)
    figure.tight_layout()
    save_figure(figure, path)


def _curve_panel(axes, result: dict, target_m: float, title: str, size: str) -> None:
    from stereo_lightning.evaluation.plots import plain_log_ticks

    rows = result["rows"]
    axes.plot([r["pairs"] for r in rows], [100 * r["rmse_m"] for r in rows], "o", alpha=0.6,
              label="each fit")  # fmt: skip
    sizes = np.array([p[0] for p in result["points"]], dtype=float)
    if result["exponent"] is not None:
        line = result["prefactor_m"] * sizes ** result["exponent"]
        axes.plot(sizes, 100 * line, "-", label=f"n^{result['exponent']:.2f}")
    axes.axhline(100 * target_m, linestyle=":", color="grey",
                 label=f"thesis {100 * target_m:.2f} cm")  # fmt: skip
    axes.set(xscale="log", yscale="log", xlabel=size, ylabel="test RMSE (cm)",
             title=f"{title}: test RMSE against training-set size")  # fmt: skip
    plain_log_ticks(axes, {r["pairs"] for r in rows})
    axes.grid(True, which="both", alpha=0.3)
    axes.legend()


def benchmark_records(result: dict, precision: str | None) -> list[dict]:
    from stereo_lightning.machine.benchrecord import with_interval

    command = "make curve"
    found = []
    values = {"reproduce_learning_curve_exponent": (result["exponent"], "exponent", "1"),
              "reproduce_thesis_size_pairs_needed": (result["size_at_target"], "size_at_target",
                                                     "pairs")}  # fmt: skip
    for name, (value, key, unit) in values.items():
        if value is not None:
            found += with_interval(name, value, result["interval"][key], unit, command, precision)
    pooled = result.get("pooled") or {}
    if pooled.get("size_at_target") is not None:
        found += with_interval("reproduce_thesis_size_pairs_needed_pooled",
                               pooled["size_at_target"], pooled["interval"], "pairs", command,
                               precision)  # fmt: skip
    lstm = result.get("cnn_lstm")
    if lstm:
        whole = max(lstm["rows"], key=lambda row: row["fraction"])
        found += with_interval(
            "curve_cnn_lstm_whole_split_test_rmse", whole["rmse_m"], whole["rmse_interval_m"],
            "m", command, precision, suffix="_m",
        )  # fmt: skip
        if lstm["exponent"] is not None:
            found += with_interval(
                "curve_cnn_lstm_exponent", lstm["exponent"], lstm["interval"]["exponent"], "1",
                command, precision,
            )  # fmt: skip
        for reading, fitted in (("", lstm), ("_pooled", lstm.get("pooled") or {})):
            reach = fitted.get("size_at_target")
            bounds = lstm["interval"]["size_at_target"] if not reading else fitted.get("interval")
            if reach is not None and bounds:
                found += with_interval(f"curve_cnn_lstm_thesis_size_sequences_needed{reading}",
                                       reach, bounds, "sequences", command, precision)  # fmt: skip
    return found


def write_outputs(args, result: dict) -> None:
    """report.json, report.md and the figure under ``args.out``; the records into
    ``args.bench_out`` where given."""
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    (args.out / "report.md").write_text(format_report(result))
    plot(result, args.out / "learning_curve.png")

    def records() -> list[dict]:
        precision = run_summary(args.runs / fit_name(1.0, 0) / "run").get("precision")
        return benchmark_records(result, precision)

    emit_records(args.bench_out, records)


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = job_parser("stereo_lightning.pipelines.curve", __doc__)
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "curve")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "gap",
                        help="run folders (make gap's: its fits are shared)")  # fmt: skip
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--workers", type=int, default=2, help="render processes")
    parser.add_argument("--bench-out", type=Path, help="merge the figures into this")
    args = parser.parse_args(argv)
    refuse_destructive_output(args.out, folder=True)  # the report folder, before any step
    s = Settings("medium", SCALES["medium"], None, args.out, args.runs, args.datasets,
                 args.workers, program=PROGRAM)  # fmt: skip
    started = time.perf_counter()
    result = run_curve(s)
    # The CNN's curve is reported as soon as its fits are done: the CNN-LSTM's three sizes
    # take many hours more (sessions, at this scale), and the report is written again after.
    write_outputs(args, result)
    result["cnn_lstm"] = run_lstm_curve(s)
    write_outputs(args, result)
    return job_done(PROGRAM, started, args.out / "report.md")


if __name__ == "__main__":
    sys.exit(main())

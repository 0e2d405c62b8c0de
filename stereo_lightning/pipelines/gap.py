"""Why is the reproduction's CNN 12× the thesis's error? One factor at a time, same size.

    python -m stereo_lightning.pipelines.gap [--train-fraction 0.25] [--variants a,b]

Each variant is one (render config, recipe) at the same training-set size (a fraction of the
medium set's train split: 1/4 is the learning curve's 813-pair point), fitted with the same
seed and early stopping as ``make reproduce`` and scored on its own test split beside SGBM +
ICP. Neighbouring variants differ in one factor, so their ratio is what that factor is worth;
the report multiplies them out against the total change. Every step is kept under
runs/gap and reports/gap, so a rerun (or the next session) continues where a kill stopped it.

The CNN-LSTM rows come after every variant's CNN: each variant's sequence set (the same rig
and image pipeline) is rendered, the CNN-LSTM (make reproduce's recipe, the curve's epoch cap)
is fitted on the same fraction of its train split from that variant's CNN, and it is scored on
the test sequences' last frames beside that CNN and SGBM + ICP there. ``--no-cnn-lstm`` leaves
them out.
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.console import job_parser
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.evaluation.bootstrap import ratio_interval
from stereo_lightning.evaluation.predictions import error_distances, read_predictions
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.formatting import cm, cm_interval, label_of
from stereo_lightning.pipelines.runs import (
    LSTM_MAX_EPOCHS,
    NO_MIRROR,
    RECIPES,
    RUN_VERSION,
    SCALES,
    Settings,
    best_checkpoint,
    classical,
    cnn_fit_name,
    evaluate,
    fit,
    last_frame_args,
    lstm_fit_name,
    predict,
    render,
    run_summary,
)
from stereo_lightning.pipelines.scoring import rows_by_label, summary
from stereo_lightning.pipelines.steps import REPO, job_done

PROGRAM = "gap"


@dataclass(frozen=True)
class Variant:
    key: str
    label: str
    render_config: str
    recipe: str  # a key of runs.RECIPES
    sequences_config: str  # the sequence set of the same rig and image pipeline (CNN-LSTM rows)
    chained: bool = True  # one step of the chain; False: a cross-check beside it (INTERACTION)


# In the order the factors are applied: each row changes one thing from the row above.
VARIANTS = (
    Variant("old-rig-thesis", "90° rig, thesis recipe", "cnn-12-20-bg-rot-boom-medium-hfov90",
            "thesis", "rnn-12-20-medium-hfov90"),
    Variant("old-rig-mirror", "90° rig, + mirroring", "cnn-12-20-bg-rot-boom-medium-hfov90",
            "mirror", "rnn-12-20-medium-hfov90"),
    Variant("fitted-rig-mirror", "70° rig (fitted), + mirroring", "cnn-12-20-bg-rot-boom-medium",
            "mirror", "rnn-12-20-medium"),
    Variant("fitted-rig-640-mirror", "70° rig, rendered 640×360 and downscaled, + mirroring",
            "cnn-12-20-bg-rot-boom-medium-640", "mirror", "rnn-12-20-medium-640"),
    # Off the chain: the rig factor under the thesis's recipe, so that two factors are also
    # measured each alone from one base and their product set against their joint change.
    Variant("fitted-rig-thesis", "70° rig (fitted), thesis recipe", "cnn-12-20-bg-rot-boom-medium",
            "thesis", "rnn-12-20-medium", chained=False),
)  # fmt: skip
CHAIN = frozenset(v.key for v in VARIANTS if v.chained)
# (base, one factor alone, the other alone, both): the recipe and the rig from the 90° rig's
# thesis recipe. A chain's ratios multiply to its total change by construction; these do not.
INTERACTION = ("old-rig-thesis", "old-rig-mirror", "fitted-rig-thesis", "fitted-rig-mirror")
# The rows of a variant's sequence table, in the report's order.
SEQUENCE_MODELS = {
    "cnn_lstm": label_of("cnn-lstm"),
    "cnn_last_frame": label_of("cnn-last-frame"),
    "classical_last_frame": label_of("sgbm-icp-last-frame"),
}
# What runs first when time is short: the new default, then the rig factor, the thesis's
# image pipeline and the recipe. The report orders them as VARIANTS does.
DEFAULT_ORDER = (
    "fitted-rig-mirror",
    "old-rig-mirror",
    "fitted-rig-640-mirror",
    "old-rig-thesis",
    "fitted-rig-thesis",
)


def settings(out: Path, runs: Path, datasets: Path, workers: int) -> Settings:
    return Settings("medium", SCALES["medium"], None, out, runs, datasets, workers, program=PROGRAM)


def run_variant(s: Settings, variant: Variant, fraction: float) -> dict:
    """Render, fit, predict and score one variant; returns its CNN and SGBM + ICP rows."""
    pairs = render(s, variant.render_config, None)
    name = cnn_fit_name(variant.key, fraction)
    extra = [*RECIPES[variant.recipe][1], "--data.init_args.train_fraction", repr(fraction)]
    run_dir = fit(s, name, SCALES["medium"].cnn_recipe, pairs, s.scale.cnn_max_epochs, extra)
    cnn = predict(s, name, run_dir)
    sgbm = classical(s, pairs, f"classical-{variant.render_config}")
    report = evaluate(s, pairs, [(variant.label, cnn), (CLASSICAL_LABEL, sgbm)])
    rows = rows_by_label(report)
    return {
        "variant": variant.key,
        "label": variant.label,
        "data": pairs.name,
        "fit": run_summary(run_dir),
        "cnn": summary(rows[variant.label], cnn),
        "classical": summary(rows[CLASSICAL_LABEL], sgbm),
    }


def run_sequences(s: Settings, variant: Variant, fraction: float) -> dict:
    """The variant's CNN-LSTM, its CNN on the last frames and SGBM + ICP there, on its
    sequence set's test split; the CNN-LSTM fitted on ``fraction`` of the train sequences,
    starting from the variant's CNN (fitted first, by run_variant)."""
    sequences = render(s, variant.sequences_config, None)
    cnn_name = cnn_fit_name(variant.key, fraction)
    cnn_run = s.runs / cnn_name / RUN_VERSION
    name = lstm_fit_name(variant.key, fraction, fraction)
    extra = ["--model.init_args.cnn_checkpoint", str(best_checkpoint(cnn_run)),
             *s.scale.rnn_extra, "--data.init_args.train_fraction", repr(fraction)]  # fmt: skip
    lstm_run = fit(s, name, s.scale.rnn_recipe, sequences, LSTM_MAX_EPOCHS, extra)
    found = {
        "cnn_lstm": predict(s, name, lstm_run),
        "cnn_last_frame": predict(s, f"{cnn_name}-last-frame", cnn_run,
                                  [*last_frame_args(sequences), *NO_MIRROR]),
        "classical_last_frame": classical(
            s, sequences, f"classical-{variant.sequences_config}", last_frames=True
        ),
    }  # fmt: skip
    report = evaluate(s, sequences, [(SEQUENCE_MODELS[k], path) for k, path in found.items()])
    rows = rows_by_label(report)
    return {
        "sequences": sequences.name,
        "lstm_fit": run_summary(lstm_run),
        **{key: summary(rows[SEQUENCE_MODELS[key]], path) for key, path in found.items()},
    }


def factors(results: list[dict], model: str = "cnn") -> list[dict]:
    """Each neighbouring pair's RMSE ratio (after / before) with its 90 % interval, and the
    product of the ratios beside the total change from the first variant to the last. Paired
    where both variants' test sets are the same poses (one dataset, or one plan rendered two
    ways, as the 640×360 pipeline is); unpaired where a rig change drew other poses. Only the
    variants that have ``model``'s row (the CNN-LSTM's come after every CNN) are chained, and
    only the chain's (``Variant.chained``)."""
    results = [r for r in results if model in r and r["variant"] in CHAIN]
    rows = []
    for before, after in itertools.pairwise(results):
        a, b = (error_distances(Path(r[model]["predictions"])) for r in (after, before))
        paired = same_test_poses(*(Path(r[model]["predictions"]) for r in (after, before)))
        rows.append({
            "from": before["label"], "to": after["label"],
            "ratio": after[model]["rmse_m"] / before[model]["rmse_m"],
            "interval": list(ratio_interval(a, b, "rmse", paired=paired)),
            "paired": paired,
        })  # fmt: skip
    return rows


def same_test_poses(first: Path, second: Path) -> bool:
    """Whether two prediction files score the same samples at the same true positions."""
    a, b = (read_predictions(path, path.stem) for path in (first, second))
    if not np.array_equal(np.sort(a.sample_ids), np.sort(b.sample_ids)):
        return False
    order_a, order_b = np.argsort(a.sample_ids), np.argsort(b.sample_ids)
    return bool(np.allclose(a.true[order_a], b.true[order_b], atol=1e-6))


def write_report(out: Path, results: list[dict], fraction: float) -> Path:
    order = [v.key for v in VARIANTS]
    results = sorted(results, key=lambda r: order.index(r["variant"]))
    lines = [
        "# The gap, one factor at a time",
        "",
        f"Training set: {fraction:g} of the medium set's train split; test: each variant's own "
        "test split. Written by `python -m stereo_lightning.pipelines.gap`.",
        "",
        "RMSE and median with their 90 % bootstrap interval over the test pairs.",
        "",
        "| variant | model | n | RMSE cm | median cm | p95 cm | x / y / z RMSE cm | best epoch |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for result in results:
        for model in ("cnn", "classical"):
            epoch = result["fit"]["best_epoch"] if model == "cnn" else "—"
            name = "CNN" if model == "cnn" else CLASSICAL_LABEL
            lines.append(f"| {result['label']} | {name} | {figures(result[model])} | {epoch} |")
    chain = {model: factors(results, model) for model in ("cnn", "classical", *SEQUENCE_MODELS)}
    if chain["cnn"]:
        lines += ["", "## One factor at a time: RMSE after / before", "",
                  "| from | to | CNN | SGBM + ICP |", "|---|---|---|---|"]  # fmt: skip
        for cnn, sgbm in zip(chain["cnn"], chain["classical"], strict=True):
            lines.append(
                f"| {cnn['from']} | {cnn['to']} | {ratio_cell(cnn)} | {ratio_cell(sgbm)} |"
            )
        product = float(np.prod([f["ratio"] for f in chain["cnn"]]))
        ends = [r for r in results if r["variant"] in CHAIN]
        total = ends[-1]["cnn"]["rmse_m"] / ends[0]["cnn"]["rmse_m"]
        lines += [
            "",
            f"CNN: the factors multiply to {product:.3f}, the change from the first variant to "
            f"the last ({total:.3f}), as a chain's ratios do by construction; each row is one "
            "factor's share of it, in this order.",
        ]
    lines += interaction_lines(results)
    lines += sequence_table(results)
    if chain["cnn_lstm"]:
        lines += ["", "## The sequences' last frames, one factor at a time: RMSE after / before",
                  "", "| from | to | CNN-LSTM | CNN, last frame | SGBM + ICP, last frame |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for row in zip(*(chain[model] for model in SEQUENCE_MODELS), strict=True):
            cells = " | ".join(ratio_cell(f) for f in row)
            lines.append(f"| {row[0]['from']} | {row[0]['to']} | {cells} |")
    out.mkdir(parents=True, exist_ok=True)
    payload = {"fraction": fraction, "variants": results, "factors": chain}
    stem = report_stem(fraction)
    (out / f"{stem}.json").write_text(json.dumps(payload, indent=2) + "\n")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    return out / f"{stem}.md"


def interaction(results: list[dict], model: str = "cnn") -> dict | None:
    """The recipe and the rig factors each measured alone from the 90° rig's thesis recipe,
    their product, and the change the two made together (INTERACTION's four variants)."""
    found = {r["variant"]: r[model]["rmse_m"] for r in results if model in r}
    if not all(key in found for key in INTERACTION):
        return None
    base, first, second, both = (found[key] for key in INTERACTION)
    product = (first / base) * (second / base)
    together = both / base
    return {"first": first / base, "second": second / base, "product": product,
            "together": together, "mismatch": product / together - 1}  # fmt: skip


def interaction_lines(results: list[dict]) -> list[str]:
    found = interaction(results)
    if found is None:
        return []
    labels = {v.key: v.label for v in VARIANTS}
    base, first, second, both = (labels[key] for key in INTERACTION)
    return [
        "", "## Two factors, each alone and together (CNN RMSE after / before)", "",
        f"From {base}: mirroring alone ({first}) {found['first']:.3f}, the fitted rig alone "
        f"({second}) {found['second']:.3f}; their product {found['product']:.3f} against "
        f"{found['together']:.3f} for both at once ({both}): the product is "
        f"{100 * found['mismatch']:+.1f} % off the joint change.",
    ]  # fmt: skip


def sequence_table(results: list[dict]) -> list[str]:
    """The CNN-LSTM, its CNN and SGBM + ICP on each variant's test sequences' last frames."""
    done = [r for r in results if "cnn_lstm" in r]
    if not done:
        return []
    lines = [
        "", "## The CNN-LSTM, on each variant's sequence set", "",
        "The same fraction of each sequence set's train split; scored on the last frame of its "
        "test sequences. The CNN-LSTM starts from the variant's CNN above.", "",
        "| variant | sequences | model | n | RMSE cm | median cm | p95 cm | x / y / z RMSE cm "
        "| best epoch |",
        "|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for result in done:
        for model, name in SEQUENCE_MODELS.items():
            epoch = result["lstm_fit"]["best_epoch"] if model == "cnn_lstm" else "—"
            lines.append(f"| {result['label']} | `{result['sequences']}` | {name} | "
                         f"{figures(result[model])} | {epoch} |")  # fmt: skip
    return lines


def figures(row: dict) -> str:
    """A summary row's cells: n, RMSE and median with their intervals, p95, per-axis RMSE."""
    axes = " / ".join(cm(row[f"rmse_{a}_m"]) for a in "xyz")
    return (f"{row['count']} | {cm_interval(row, 'rmse')} | {cm_interval(row, 'median')} | "
            f"{cm(row['p95_m'])} | {axes}")  # fmt: skip


def ratio_cell(factor: dict) -> str:
    low, high = factor["interval"]
    return f"{factor['ratio']:.2f} [{low:.2f}, {high:.2f}]"


def report_stem(fraction: float) -> str:
    """``report`` at the default 813 pairs; another size's report beside it, never over it
    (the runs, predictions and SGBM + ICP's files are already apart or shared)."""
    return "report" if fraction == 0.25 else f"report-train{fraction:g}"


def benchmark_records(results: list[dict], fraction: float) -> list[dict]:
    """Each variant's CNN and SGBM + ICP test RMSE and median, with their 90 % intervals;
    named ``gap_<variant>_…`` at the default 1/4 of the split and ``gap_train<fraction>_
    <variant>_…`` at any other, so that one size's figures never replace another's."""
    from stereo_lightning.machine.benchrecord import record

    default = fraction == 0.25
    command = "make gap" + ("" if default else f" GAP_ARGS='--train-fraction {fraction}'")
    prefix = "gap" if default else f"gap_train{fraction:g}".replace(".", "p")
    records = []
    for result in results:
        precision = result["fit"].get("precision")
        for model in ("cnn", "classical", *SEQUENCE_MODELS):
            if model not in result:
                continue
            row = result[model]
            stem = f"{prefix}_{result['variant'].replace('-', '_')}_{model}_test"
            for key in ("rmse", "median"):
                records.append(record(f"{stem}_{key}_m", row[f"{key}_m"], "m", command, precision))
                for end, value in zip(("low", "high"), row[f"{key}_interval_m"], strict=True):
                    records.append(record(f"{stem}_{key}_{end}_m", value, "m", command, precision))
    return records


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = job_parser("stereo_lightning.pipelines.gap", __doc__)
    known = {v.key: v for v in VARIANTS}
    parser.add_argument(
        "--variants", default=",".join(DEFAULT_ORDER),
        help=f"comma-separated, in this order (default {','.join(DEFAULT_ORDER)})",
    )  # fmt: skip
    parser.add_argument(
        "--train-fraction", type=float, default=0.25,
        help="the share of each variant's train split every fit uses (default 0.25: 813 "
        "pairs; 1: all 3,251, the decomposition at the reproduction's size)",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "gap", help="report folder")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "gap", help="run folders")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets",
                        help="where the variants' datasets are rendered")  # fmt: skip
    parser.add_argument("--workers", type=int, default=2, help="render processes")
    parser.add_argument("--bench-out", type=Path, help="merge the figures into this")
    parser.add_argument(
        "--no-cnn-lstm", action="store_true",
        help="leave out the CNN-LSTM rows (each variant's sequence set, rendered and fitted "
        "after every variant's CNN)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    chosen = [name for name in args.variants.split(",") if name]
    unknown = [name for name in chosen if name not in known]
    if unknown or not chosen:
        parser.error(f"unknown variants {unknown}; choose from {', '.join(known)}")
    if not 0 < args.train_fraction <= 1:
        parser.error(f"--train-fraction must lie in (0, 1], got {args.train_fraction}")
    refuse_destructive_output(args.out, folder=True)  # the report folder, before any step
    s = settings(args.out, args.runs, args.datasets, args.workers)
    started = time.perf_counter()
    results = []
    for name in chosen:
        results.append(run_variant(s, known[name], args.train_fraction))
        write_report(args.out, results, args.train_fraction)  # what is done so far
    for result in [] if args.no_cnn_lstm else results:
        if not known[result["variant"]].chained:
            continue  # the CNN cross-check needs no sequences
        result.update(run_sequences(s, known[result["variant"]], args.train_fraction))
        write_report(args.out, results, args.train_fraction)
    report = args.out / f"{report_stem(args.train_fraction)}.md"
    return job_done(PROGRAM, started, report, args.bench_out,
                    lambda: benchmark_records(results, args.train_fraction))  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())

"""`make demo-seeds`: the demo's learned rows at several training seeds, and their spread.

    python -m stereo_lightning.pipelines.demo_seeds [--seeds 0,1,2]

The demo trains its CNN and CNN-LSTM on a few hundred samples for a few epochs, so what they
reach moves with the training seed. This runs the demo's own learned steps
(``demo_runs.train_learned``: the same renders, recipes and epochs) once per seed, into
reports/demo-seeds/seed<N>/ and runs/demo-seeds/seed<N>/, scores each as the demo does, and
tabulates per seed the CNN's and the CNN-LSTM's test RMSE and R², the CNN on the sequences'
last frames, and whether the CNN-LSTM earned its frames (beat that CNN and the test split's
mean); then the range over the seeds. Steps already done are skipped, so a rerun continues.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from stereo_lightning.console import program
from stereo_lightning.errors import OneLineParser, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.demo_runs import (
    CNN_LABEL,
    CNN_LAST_FRAME_LABEL,
    LSTM_LABEL,
    PAIRS,
    SEQUENCES,
    Settings,
    evaluate,
    lstm_beats,
    overall,
    render,
    train_learned,
)
from stereo_lightning.pipelines.formatting import cm
from stereo_lightning.pipelines.steps import REPO

COLUMNS = {  # report key: (dataset, model label)
    "cnn": (PAIRS, CNN_LABEL),
    "cnn_last_frame": (SEQUENCES, CNN_LAST_FRAME_LABEL),
    "cnn_lstm": (SEQUENCES, LSTM_LABEL),
}


def run_seed(seed: int, out: Path, runs: Path, datasets: Path, epochs: tuple[int, int]) -> dict:
    """The demo's learned models at one training seed, scored on the demo's test splits."""
    s = Settings(out / f"seed{seed}", runs / f"seed{seed}", datasets, *epochs, 2, [], seed)
    s.out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    pairs = render(PAIRS, s, timings)
    sequences = render(SEQUENCES, s, timings)
    learned = train_learned(pairs, sequences, s, timings)
    reports = {
        PAIRS: evaluate(pairs, [(CNN_LABEL, learned.cnn)], s),
        SEQUENCES: evaluate(sequences, [(LSTM_LABEL, learned.lstm),
                                        (CNN_LAST_FRAME_LABEL, learned.cnn_last_frame)], s),
    }  # fmt: skip
    row = {"seed": seed}
    for key, (dataset, label) in COLUMNS.items():
        found = overall(reports, dataset, label)
        row[key] = {"rmse_m": found["rmse_m"], "r2": found["r2"], "count": found["count"]}
    beats_cnn, beats_mean = lstm_beats(reports)
    row["beat_the_mean"] = bool(row["cnn"]["r2"] > 0 and beats_mean)
    row["earns_its_frames"] = beats_cnn and beats_mean
    return row


def format_report(rows: list[dict], epochs: tuple[int, int]) -> str:
    lines = [
        "# make demo's learned rows at several training seeds",
        "",
        f"The demo's CNN ({epochs[0]} epochs at most) and Transfer-train CNN-LSTM ({epochs[1]}) "
        "on the demo's renders, one fit of each per training seed; test RMSE in cm and R². "
        "Written by `python -m stereo_lightning.pipelines.demo_seeds` (`make demo-seeds`).",
        "",
        "| seed | CNN, test pairs | CNN, sequences' last frames | CNN-LSTM | "
        "both beat the mean | CNN-LSTM beats its CNN |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [f"{cm(row[k]['rmse_m'])} (R² {row[k]['r2']:.2f})" for k in COLUMNS]
        cells += ["yes" if row[k] else "no" for k in ("beat_the_mean", "earns_its_frames")]
        lines.append(f"| {row['seed']} | " + " | ".join(cells) + " |")
    ranges = []
    for key, (_, label) in COLUMNS.items():
        values = [row[key]["rmse_m"] for row in rows]
        ranges.append(f"{label} {cm(min(values))}–{cm(max(values))} cm")
    earned = sum(row["earns_its_frames"] for row in rows)
    above = sum(row["beat_the_mean"] for row in rows)
    lines += [
        "",
        f"Range over {len(rows)} seeds: " + "; ".join(ranges) + ". Both learned rows beat the "
        f"mean predictor (R² > 0 on their test split; R² 0 is the split's own mean) in {above} "
        f"of {len(rows)}; the CNN-LSTM also beat the CNN it started from, on the same last "
        f"frames, in {earned} of {len(rows)}.",
    ]
    return "\n".join(lines) + "\n"


def seed_list(text: str) -> list[int]:
    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds joined by commas, got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"expected distinct seeds ≥ 0, got {text!r}")
    return seeds


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(
        prog=program("python -m stereo_lightning.pipelines.demo_seeds"),
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("--seeds", type=seed_list, default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "demo-seeds")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "demo-seeds")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--cnn-epochs", type=int, default=10)
    parser.add_argument("--rnn-epochs", type=int, default=8)
    args = parser.parse_args(argv)
    refuse_destructive_output(args.out, folder=True)  # the report folder, before any seed
    started = time.perf_counter()
    epochs = (args.cnn_epochs, args.rnn_epochs)
    rows = [run_seed(seed, args.out, args.runs, args.datasets, epochs) for seed in args.seeds]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps({"rows": rows}, indent=2) + "\n")
    (args.out / "report.md").write_text(format_report(rows, epochs))
    minutes = (time.perf_counter() - started) / 60
    print(f"[demo-seeds] done in {minutes:.1f} min; report: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`make demo`: the whole pipeline on a small default, with real numbers from this run.

Each step is the command a user would type (render, fit, predict, evaluate), run as a child
process, so the demo exercises exactly the public entry points and this process imports
neither bpy nor torch. Steps whose output already exists are skipped, so an interrupted demo
continues where it stopped. The report (``reports/demo/report.md`` and ``report.json``) puts
every number beside the thesis's, and says how small the run was.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from pathlib import Path

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.console import job_parser
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.estimator.estimator import SHIPPED_WEIGHTS
from stereo_lightning.evaluation.thesis import REPORTED
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.demo_runs import (
    CNN_LABEL,
    CNN_LAST_FRAME_LABEL,
    LSTM_LABEL,
    PAIRS,
    SEQUENCES,
    SPHERE,
    Settings,
    evaluate,
    lstm_beats,
    overall,
    render,
    run,
    train_learned,
)
from stereo_lightning.pipelines.formatting import cm
from stereo_lightning.pipelines.steps import (
    PY,
    REPO,
    classical_command,
)

# docs/thesis.md §7: what the thesis reports for the closest model and data, per demo row.
THESIS = {
    row: (REPORTED[key].what, REPORTED[key].text)
    for row, key in (
        ("svr", "svr"), ("yolo", "yolo"), ("cnn_lstm", "cnn_lstm"), ("classical", "classical"),
        ("cnn_last_frame", "cnn_last_frame"),
        ("cnn_lstm_stream_fp32", "cnn_lstm_stream"), ("cnn_lstm_stream_int8", "cnn_lstm_stream"),
    )
}  # fmt: skip


def fit_svr(data: Path, s: Settings, timings: dict) -> Path:
    predictions = s.out / "predictions" / "svr.parquet"
    if predictions.exists():
        return predictions
    run_dir = s.runs / "svr"
    if run_dir.exists():
        run_dir = s.runs / f"svr-{int(time.time())}"  # the SVR CLI never reuses a folder
    fit = [PY, "-m", "stereo_lightning.svr", "fit", "--data", str(data), "--out", str(run_dir)]
    fit += s.svr_args
    grid = "full grid" if not s.svr_args else " ".join(s.svr_args)
    timings["fit SVR"] = run(f"fit SVR ({grid})", fit, s.out / "logs" / "fit-svr.log")
    predict = [PY, "-m", "stereo_lightning.svr", "predict", "--model", str(run_dir)]
    predict += ["--data", str(data), "--split", "test", "--out", str(predictions)]
    run("predict SVR", predict, s.out / "logs" / "predict-svr.log")
    return predictions


def stream(checkpoint: Path, data: Path, precision: str, s: Settings, timings: dict) -> Path:
    """The CNN-LSTM through the streaming predictor at ``precision``, over the test split."""
    predictions = s.out / "predictions" / f"cnn-lstm-stream-{precision}.parquet"
    if not predictions.exists():
        args = [PY, "-m", "stereo_lightning.inference.stream_predict", str(checkpoint)]
        args += ["--data", str(data), "--split", "test", "--precision", precision]
        args += ["--out", str(predictions)]
        log = s.out / "logs" / f"stream-{precision}.log"
        timings[f"stream {precision}"] = run(f"stream CNN-LSTM ({precision})", args, log)
    return predictions


def classical(data: Path, s: Settings, timings: dict) -> Path:
    predictions = s.out / "predictions" / "classical.parquet"
    if not predictions.exists():
        args = classical_command(data, predictions)
        timings["SGBM + ICP"] = run("SGBM + ICP", args, s.out / "logs" / "classical.log")
    return predictions


# The shipped estimator on the demo's test pairs (with the finish, then the key points alone):
# no training, so it runs wherever the weights are.
ESTIMATOR_ROWS = {
    "estimator": ("Shipped estimator: key points + SGBM + ICP", "sgbm-icp"),
    "estimator_keypoints": ("Shipped estimator: key points alone", "none"),
}


def shipped_estimator(data: Path, s: Settings, timings: dict) -> dict[str, Path]:
    """The shipped estimator's predictions of the test split per row of ESTIMATOR_ROWS, and
    its picture of the first test pair (``estimate.png``); none without shipped weights."""
    if not SHIPPED_WEIGHTS.is_file():
        return {}
    found = {}
    for key, (label, finish) in ESTIMATOR_ROWS.items():
        predictions = s.out / "predictions" / f"{key}.parquet"
        if not predictions.exists():
            args = [PY, "-m", "stereo_lightning.estimator", "--data", str(data),
                    "--split", "test", "--out", str(predictions), "--finish", finish]  # fmt: skip
            timings[label] = run(label, args, s.out / "logs" / f"{key}.log")
        found[label] = predictions
    picture = s.out / "estimate.png"
    if not picture.exists():
        args = [PY, "scripts/estimate_figure.py", "--data", str(data), "--out", str(picture)]
        run("estimator picture", args, s.out / "logs" / "estimate-figure.log")
    return found


def latencies(s: Settings) -> dict[str, float]:
    """Batch-1 latency of the YOLO CNN and of the streaming CNN-LSTM per new frame (ms)."""
    path = s.out / "latency.json"
    if not path.exists():
        args = [PY, "scripts/bench_latency.py", "--cnns", "yolo", "--iterations", "30"]
        args += ["--out", str(path)]
        run("latency", args, s.out / "logs" / "latency.log")
    records = json.loads(path.read_text())

    def best(pattern: str) -> float | None:
        values = [
            r["value"]
            for r in records
            if re.fullmatch(pattern, r["name"]) and r["value"] is not None
        ]
        return min(values) if values else None

    return {
        # wall-clock medians of the exact (fp32) paths; the *_cpu_* records are CPU time
        "yolo": best(r"cnn_yolo_batch1_t\d+_median_ms"),  # the tuned fp32 path, no variant
        "cnn_lstm": best(
            r"cnn_lstm_yolo_stream_fp32(_onnxruntime_cnn)?_frame_total_t\d+_median_ms"
        ),
    }


def table_rows(reports: dict, latency: dict) -> list[list[str]]:
    rows = []
    for key, (dataset, label) in {
        "svr": (SPHERE, "SVR"),
        "yolo": (PAIRS, CNN_LABEL),
        "classical": (PAIRS, CLASSICAL_LABEL),
        "cnn_lstm": (SEQUENCES, LSTM_LABEL),
        "cnn_last_frame": (SEQUENCES, CNN_LAST_FRAME_LABEL),
        "cnn_lstm_stream_fp32": (SEQUENCES, "CNN-LSTM streaming, fp32"),
        "cnn_lstm_stream_int8": (SEQUENCES, "CNN-LSTM streaming, int8"),
        **{key: (PAIRS, label) for key, (label, _) in ESTIMATOR_ROWS.items()},
    }.items():
        entry = next((m for m in reports[dataset]["models"] if m["label"] == label), None)
        if entry is None:  # the estimator's rows, without shipped weights
            continue
        o = entry["overall"]
        if key in latency and latency[key] is not None:
            ms = f"{latency[key]:.1f}"
        elif entry.get("latency"):
            ms = f"{entry['latency']['median_ms']:.1f}"
        else:
            ms = "—"
        axes = " / ".join(cm(o[f"rmse_{a}_m"]) for a in "xyz")
        rows.append(
            [
                label,
                dataset,
                str(o["count"]),
                cm(o["rmse_m"]),
                axes,
                f"{o['r2']:.4f}",
                ms,
                f"{THESIS[key][1]} ({THESIS[key][0]})" if key in THESIS else "—",
            ]
        )
    return rows


def lstm_verdict(reports: dict) -> str:
    """Does the CNN-LSTM earn its frames in this run? (``lstm_beats``)"""
    lstm = overall(reports, SEQUENCES, LSTM_LABEL)
    cnn = overall(reports, SEQUENCES, CNN_LAST_FRAME_LABEL)
    beats_cnn, beats_mean = lstm_beats(reports)
    verdict = "earns its frames" if beats_cnn and beats_mean else "does not earn its frames"
    return (
        f"**The CNN-LSTM {verdict} in this run**: {cm(lstm['rmse_m'])} cm, R² "
        f"{lstm['r2']:.2f}, against {cm(cnn['rmse_m'])} cm for the CNN it started from on the "
        f"same {cnn['count']} last frames ({'beaten' if beats_cnn else 'not beaten'}) and the "
        f"test split's own mean (R² 0: {'beaten' if beats_mean else 'not beaten'})."
    )


def write_report(reports: dict, latency: dict, timings: dict, s: Settings) -> str:
    header = [
        "model",
        "data",
        "test n",
        "RMSE cm",
        "RMSE x / y / z cm",
        "R²",
        "latency ms",
        "thesis",
    ]
    rows = table_rows(reports, latency)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    table = "\n".join(lines)
    cards = {n: json.loads((s.datasets / n / "dataset.json").read_text()) for n in reports}
    sizes = ", ".join(
        f"{n}: {c['frames']} frames at {c['camera']['resolution'][0]}×"
        f"{c['camera']['resolution'][1]}"
        for n, c in cards.items()
    )
    spent = ", ".join(f"{k} {v:.0f} s" for k, v in timings.items())
    text = f"""# make demo — results of this run

{table}

{lstm_verdict(reports)}

**How small this run was.** Datasets {sizes} (the thesis: 229 sphere images, 46,656 pairs,
15,625 sequences at 320×180 and 640×360). The CNN trained for at most {s.cnn_epochs} epochs and
the CNN-LSTM for {s.rnn_epochs}, training seed {s.seed} (the thesis: up to 100 with early
stopping, on two V100s). The test splits hold a few dozen samples, so these numbers carry wide
error bars and say that the pipeline works end to end, not how good the models can get. Latency
is batch 1 on this machine's CPU ({os.cpu_count()} cores): the CNN's and the streaming
CNN-LSTM's per new frame from `scripts/bench_latency.py`, the SGBM + ICP pipeline's per pair as
it ran. The two streaming rows are the trained CNN-LSTM run frame by frame
(`stereo_lightning.inference.stream_predict`, one CNN pass per new frame, the open windows' LSTM
states kept): at fp32 its answers are the batch model's, at int8 (8-bit recurrent weights) they
show what the faster path costs in accuracy; their latency is the last frame's, recurrent
products included, as they ran. The thesis's numbers are for its own data; the SGBM + ICP
row and the shipped estimator's are measured on the same test split as the CNN.
{estimator_note(s)}

Per-dataset reports with range bands, disparity-pixel errors and residual plots:
{", ".join(f"[{n}]({n}/report.md)" for n in reports)}. Step times: {spent}.
"""
    (s.out / "report.md").write_text(text)
    (s.out / "report.json").write_text(
        json.dumps({"reports": reports, "latency_ms": latency, "timings_s": timings}, indent=2)
    )
    return table


def estimator_note(s: Settings) -> str:
    """What the shipped estimator's rows are (trained on the medium set, not in this run),
    with its picture; or why they are missing."""
    if not SHIPPED_WEIGHTS.is_file():
        where = (
            SHIPPED_WEIGHTS.relative_to(REPO)
            if SHIPPED_WEIGHTS.is_relative_to(REPO)
            else SHIPPED_WEIGHTS
        )
        return f"\nThe shipped estimator's rows are missing: no weights at `{where}`."
    return ("\nThe shipped estimator was not trained in this run: its weights "
            "(`stereo_lightning/estimator/shipped/`, MODEL_CARD.md beside them) answer the "
            "same test pairs, by `stereo-lightning estimate`, its latency per pair as it ran. "
            "Its first test pair, the landmarks it found and the template at its estimate:\n\n"
            "![the estimator on a test pair](estimate.png)")  # fmt: skip


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = job_parser("stereo_lightning.pipelines.demo", __doc__)
    parser.add_argument("--out", type=Path, help="default reports/demo (--seed N: demo-seedN)")
    parser.add_argument("--runs", type=Path, help="default runs/demo (--seed N: demo-seedN)")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--cnn-epochs", type=int, default=10)
    parser.add_argument("--rnn-epochs", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2, help="render processes")
    parser.add_argument("--seed", type=int, default=0,
                        help="the training seed of the CNN and the CNN-LSTM")  # fmt: skip
    parser.add_argument(
        "--svr-args",
        default="",
        help='extra `svr fit` options, e.g. "--C 1,30" (default: full grid)',
    )
    args = parser.parse_args(argv)
    # Another seed, another folder: a finished step is skipped by its output, so seeds must
    # not share one.
    folder = "demo" if args.seed == 0 else f"demo-seed{args.seed}"
    s = Settings(
        args.out or REPO / "reports" / folder,
        args.runs or REPO / "runs" / folder,
        args.datasets,
        args.cnn_epochs,
        args.rnn_epochs,
        args.workers,
        args.svr_args.split(),
        args.seed,
    )
    refuse_destructive_output(s.out, folder=True)  # the report folder, before any step
    s.out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    started = time.perf_counter()

    sphere = render(SPHERE, s, timings)
    pairs = render(PAIRS, s, timings)
    sequences = render(SEQUENCES, s, timings)

    svr = fit_svr(sphere, s, timings)
    learned = train_learned(pairs, sequences, s, timings)
    streamed = {
        p: stream(learned.lstm_checkpoint, sequences, p, s, timings) for p in ("fp32", "int8")
    }
    sgbm = classical(pairs, s, timings)
    shipped = shipped_estimator(pairs, s, timings)

    reports = {
        SPHERE: evaluate(sphere, [("SVR", svr)], s),
        PAIRS: evaluate(
            pairs, [(CNN_LABEL, learned.cnn), (CLASSICAL_LABEL, sgbm), *shipped.items()], s
        ),
        SEQUENCES: evaluate(
            sequences,
            [
                (LSTM_LABEL, learned.lstm),
                (CNN_LAST_FRAME_LABEL, learned.cnn_last_frame),
                ("CNN-LSTM streaming, fp32", streamed["fp32"]),
                ("CNN-LSTM streaming, int8", streamed["int8"]),
            ],
            s,
        ),
    }
    table = write_report(reports, latencies(s), timings, s)
    print(f"\n{table}\n")
    minutes = (time.perf_counter() - started) / 60
    print(f"[demo] done in {minutes:.1f} min; report: {s.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

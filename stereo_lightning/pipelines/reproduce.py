"""`make reproduce`: the largest reproduction of the thesis this CPU can make, in one command.

Renders a 12–20 m single-pair set (ground, rotation noise, boom) and a 12–20 m sequence set;
trains the YOLO-inspired CNN with early stopping, on all of the train split and on 1/16 and 1/4
of it (the learning curve); trains a Transfer-train CNN-LSTM from the best CNN; runs SGBM + ICP
on the same test splits; scores "CNN on the last frame" of each test sequence beside the
CNN-LSTM; and writes ``report.md`` and ``report.json`` with the thesis's numbers beside ours.

Every step is a public command run as a child process (see stereo_lightning.pipelines.steps). A step
whose result exists is skipped; a killed render continues with ``--resume``; a killed fit
continues from its run folder's ``last.ckpt`` (the last finished epoch, with the same best
checkpoint and early-stopping state). So rerunning the same command after a kill, at any
point, continues where it stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.console import program
from stereo_lightning.evaluation.thesis import REPORTED, TRAINING_PAIRS
from stereo_lightning.evaluation.thesis import figure as thesis_figure
from stereo_lightning.pipelines.steps import (
    PY,
    REPO,
    classical_command,
    evaluate_command,
    fit_command,
    newest,
    render_args,
    run_step,
)

PROGRAM = "reproduce"
RUN_VERSION = "run"  # one fixed run folder per model, so a rerun continues it
FIT_DONE = "fit.done"


@dataclass(frozen=True)
class Scale:
    """What one SCALE renders and trains. Counts of None keep the render config's."""

    pairs_config: str
    sequences_config: str
    cnn_train_config: str
    rnn_train_config: str
    pairs_count: int | None = None
    sequences_count: int | None = None
    cnn_max_epochs: int = 100
    rnn_max_epochs: int = 100
    patience_epochs: int = 20
    learning_curve_fractions: tuple[float, ...] = (1 / 16, 1 / 4)
    rnn_extra: tuple[str, ...] = ()
    pose_train_config: str | None = None  # the 6-DoF row: position, attitude and σ
    pose_max_epochs: int = 100


SCALES = {
    # 5,000 pairs (3,251 train) and 1,500 sequences (1,147 train) at 320×180. To fit two
    # CNN recipes, the learning curve and the CNN-LSTM into about 2 hours on 2 cores, fits
    # stop after 10 epochs without a better validation RMSE (the thesis: 20) and at 40 epochs
    # (CNN) or 12 (CNN-LSTM: 3 with its CNN frozen, then 2.5 min an epoch on the AMX
    # machine); docs/reproduction.md says what that costs.
    "medium": Scale(
        "cnn-12-20-bg-rot-boom-medium",
        "rnn-12-20-medium",
        "yolo-cnn-12-20-bg-rot-boom-medium",
        "transfer-train-rnn-12-20-medium",
        pose_train_config="pose-yolo-cnn-12-20-bg-rot-boom-medium",
        pose_max_epochs=30,  # the allocentric head still improved at epoch 14 of 20 (docs/pose.md)
        cnn_max_epochs=40,
        rnn_max_epochs=12,
        patience_epochs=10,
    ),
    # Minutes, for tests: the pipeline, not the numbers.
    "small": Scale(
        "cnn-12-20-bg-rot-boom-small",
        "rnn-12-20-small",
        "yolo-cnn-12-20-bg-rot-boom-small",
        "transfer-train-rnn-12-20-small",
        pose_train_config="pose-yolo-cnn-12-20-bg-rot-boom-small",
        pose_max_epochs=2,
        pairs_count=96,
        sequences_count=40,
        cnn_max_epochs=2,
        rnn_max_epochs=2,
        patience_epochs=2,
        learning_curve_fractions=(1 / 4,),
        rnn_extra=("--model.init_args.cnn_warmup_epochs", "1"),
    ),
}

# What the thesis reports for the same models and data (its tables; test splits).
THESIS_M = {key: REPORTED[key].metres for key in ("yolo", "cnn_lstm", "classical")}
THESIS_TEXT = {
    key: thesis_figure(key) for key in ("yolo", "cnn_lstm", "cnn_last_frame", "classical")
}


@dataclass
class Settings:
    scale_name: str
    scale: Scale
    seed: int | None
    out: Path
    runs: Path
    datasets: Path
    workers: int
    timings: dict[str, float] = field(default_factory=dict)
    pose: bool = False  # the 6-DoF row beyond the thesis (make reproduce POSE=1)
    program: str = PROGRAM  # the job whose steps these are, as its progress lines name it

    @property
    def suffix(self) -> str:
        return "" if self.seed is None else f"-seed{self.seed}"

    def dataset(self, config_name: str) -> Path:
        return self.datasets / f"{config_name}{self.suffix}"

    def log(self, name: str) -> Path:
        return self.out / "logs" / f"{name}.log"


TIMINGS = "timings.json"  # every step's seconds, summed over the invocations that ran it


def step(s: Settings, name: str, args: list[str], log: str) -> None:
    path = s.out / TIMINGS
    if not s.timings and path.exists():
        s.timings.update(json.loads(path.read_text()))
    seconds = run_step(name, args, s.log(log), s.program)
    s.timings[name] = s.timings.get(name, 0.0) + seconds
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(s.timings, indent=2) + "\n")


def render(s: Settings, config_name: str, count: int | None) -> Path:
    out = s.dataset(config_name)
    extra = [] if count is None else ["--count", str(count)]
    extra += [] if s.seed is None else ["--seed", str(s.seed)]
    args = render_args(f"configs/render/{config_name}.yaml", out, s.workers, extra)
    step(s, f"render {out.name}", args, f"render-{out.name}")
    return out


def fit(s: Settings, name: str, config: str, data: Path, epochs: int, extra=()) -> Path:
    """Fit one model into runs/<name>/run; continues from last.ckpt after a kill. Returns
    the run folder."""
    run_dir = s.runs / name / RUN_VERSION
    if (run_dir / FIT_DONE).exists():
        return run_dir
    patience = ["--early_stopping.patience_epochs", str(s.scale.patience_epochs)]
    args = fit_command(
        f"configs/train/{config}.yaml", data, save_dir=s.runs, name=name, version=RUN_VERSION,
        dataset_name=dataset_name(data), max_epochs=epochs, extra=[*patience, *extra],
    )  # fmt: skip
    last = run_dir / "checkpoints" / "last.ckpt"
    if last.exists():
        args += ["--ckpt_path", str(last)]
    step(s, f"train {name}", args, f"fit-{name}")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / FIT_DONE).write_text(time.strftime("%Y-%m-%dT%H:%M:%S\n"))
    return run_dir


def best_checkpoint(run_dir: Path) -> Path:
    return newest("checkpoints/best_*.ckpt", run_dir)


def predict(s: Settings, name: str, run_dir: Path, extra=()) -> Path:
    """Predictions of the run's best checkpoint (its own test split unless ``extra`` says)."""
    predictions = s.out / "predictions" / f"{name}.parquet"
    if predictions.exists():
        return predictions
    args = [PY, "-m", "stereo_lightning", "predict", "--config", str(run_dir / "config.yaml")]
    args += ["--ckpt_path", str(best_checkpoint(run_dir))]
    args += [
        "--prediction_writer.output",
        str(predictions),
        "--prediction_writer.overwrite",
        "true",
    ]
    args += [
        "--trainer.logger",
        "false",
        "--trainer.default_root_dir",
        str(s.out / "predict" / name),
    ]
    step(s, f"predict {name}", [*args, *extra], f"predict-{name}")
    return predictions


def classical(s: Settings, data: Path, name: str, last_frames: bool = False) -> Path:
    predictions = s.out / "predictions" / f"{name}.parquet"
    if not predictions.exists() or not has_attitude(predictions):  # older files lack ICP's
        args = classical_command(data, predictions, overwrite=True, last_frames=last_frames)
        step(s, f"SGBM + ICP on {data.name}", args, f"classical-{name}")
    return predictions


def has_attitude(predictions: Path) -> bool:
    import pyarrow.parquet as pq

    return "roll_pred" in pq.read_schema(predictions).names


def evaluate(s: Settings, data: Path, entries: list[tuple[str, Path]]) -> dict:
    out = s.out / data.name
    args = evaluate_command(data, out, entries)
    step(s, f"evaluate on {data.name}", args, f"evaluate-{data.name}")
    return json.loads((out / "report.json").read_text())


def dataset_name(data: Path) -> str:
    return json.loads((Path(data) / "dataset.json").read_text())["name"]


# -- what the runs say ---------------------------------------------------------------------------
def run_summary(run_dir: Path) -> dict:
    """Best epoch, epochs run and precision of a finished fit, from its folder."""
    import yaml

    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    best = best_checkpoint(run_dir).name  # best_epoch012_val_rmse1.2345.ckpt
    epoch = int(best.split("_")[1].removeprefix("epoch"))
    val_rmse = float(best.removesuffix(".ckpt").split("val_rmse")[1])
    metrics = run_dir / "metrics.json"
    summary = {
        "best_epoch": epoch,
        "best_val_rmse_m": val_rmse,
        "precision": str(config["trainer"].get("precision")),
        "train_fraction": float(config["data"]["init_args"].get("train_fraction", 1.0)),
    }
    if metrics.exists():
        summary.update(json.loads(metrics.read_text()))
    return summary


def fit_learning_curve(points: list[tuple[int, float]], target_m: float) -> dict:
    """Least-squares line through (log n, log RMSE): RMSE ≈ a·n^b. Returns the exponent b,
    the prefactor a and the train-set size at which the line reaches ``target_m``."""
    import numpy as np

    n = np.array([p[0] for p in points], dtype=float)
    rmse = np.array([p[1] for p in points], dtype=float)
    if len(points) < 2 or len(set(n.tolist())) < 2:
        return {"exponent": None, "prefactor_m": None, "size_at_target": None}
    slope, intercept = np.polyfit(np.log(n), np.log(rmse), 1)
    size = math.exp((math.log(target_m) - intercept) / slope) if slope < 0 else None
    return {
        "exponent": float(slope),
        "prefactor_m": float(math.exp(intercept)),
        "size_at_target": size,
        "target_m": target_m,
    }


def learning_curve_interval(s: Settings, chosen: str, fractions, points) -> dict | None:
    """The exponent's and the target size's 90 % intervals, from each curve point's test
    predictions (the same test pairs at every size); None if a file is missing."""
    from stereo_lightning.evaluation.bootstrap import curve_interval
    from stereo_lightning.evaluation.predictions import error_distances

    distances = []
    for fraction in fractions:
        name = f"yolo-{chosen}" if fraction == 1.0 else f"yolo-{chosen}-train{fraction:.4f}"
        path = s.out / "predictions" / f"{name}.parquet"
        if not path.exists() or len(points) < 2:
            return None
        distances.append(error_distances(path))
    sizes = sorted(n for n, _ in points)
    found = curve_interval(sizes, distances, THESIS_M["yolo"])
    return {key: [float(v) for v in value] for key, value in found.items()}


def plot_learning_curve(points, fit_result, classical_m: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from stereo_lightning.evaluation.plots import save_figure

    figure, axes = plt.subplots(figsize=(6, 4.2))
    n = np.array([p[0] for p in points], dtype=float)
    rmse = np.array([p[1] for p in points], dtype=float)
    axes.loglog(n, rmse, "o", color="C0", label="YOLO-inspired CNN, test")
    if fit_result["exponent"] is not None:
        reach = fit_result["size_at_target"] or n.max() * 4
        grid = np.geomspace(n.min(), max(n.max(), min(reach, n.max() * 1e4)), 100)
        axes.loglog(
            grid,
            fit_result["prefactor_m"] * grid ** fit_result["exponent"],
            "--",
            color="C0",
            label=f"fit: RMSE ∝ n^{fit_result['exponent']:.2f}",
        )
    axes.axhline(classical_m, color="C3", label="SGBM + ICP, same test split")
    axes.axhline(THESIS_M["yolo"], color="0.5", linestyle=":", label="thesis, 46,656 pairs")
    axes.set_xlabel("training pairs")
    axes.set_ylabel("test RMSE (m)")
    axes.legend(fontsize=8)
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    save_figure(figure, path, dpi=120)


def model_row(report: dict, label: str) -> dict:
    return next(m for m in report["models"] if m["label"] == label)["overall"]


def cm(value) -> str:
    return "—" if value is None else f"{100 * value:.1f}"


def table(rows: list[tuple[str, dict, str]]) -> str:
    header = "| model | test n | RMSE cm | x / y / z RMSE cm | median cm | p95 cm | R² | thesis |"
    lines = [header, "|---|---|---|---|---|---|---|---|"]
    for label, o, thesis in rows:
        axes = " / ".join(cm(o[f"rmse_{a}_m"]) for a in "xyz")
        lines.append(
            f"| {label} | {o['count']} | {cm(o['rmse_m'])} | {axes} | {cm(o.get('median_m'))} "
            f"| {cm(o['p95_m'])} | {o['r2']:.3f} | {thesis} |"
        )
    return "\n".join(lines)


def verdict(ours: float, baseline: float, ours_label: str, baseline_label: str) -> str:
    numbers = f"{cm(ours)} cm against {cm(baseline)} cm"
    if ours < baseline:
        ratio = f"{baseline / ours:.2f}× lower RMSE"
        return f"**{ours_label} beats {baseline_label}**: {numbers} ({ratio})."
    return (
        f"**{ours_label} does not beat {baseline_label}**: {numbers} "
        f"({ours / baseline:.2f}× higher RMSE)."
    )


# -- the whole job -------------------------------------------------------------------------------
# The CNN recipes trained at every scale: the thesis's, and the same with left–right mirroring
# (stereo_lightning.data.datamodules.mirror_left_right), which doubles what the train split
# shows the network and keeps every label exact. The CNN-LSTM starts from the one with the
# lower validation RMSE; the test split only reports.
POSE_LABEL = "YOLO-inspired CNN + attitude + σ (beyond the thesis)"
RECIPES = {
    "thesis": ("YOLO-inspired CNN, thesis recipe", ()),
    "mirror": ("YOLO-inspired CNN, + mirroring", ("--data.init_args.mirror", "true")),
}


def reproduce(s: Settings) -> dict:
    sc = s.scale
    pairs = render(s, sc.pairs_config, sc.pairs_count)
    sequences = render(s, sc.sequences_config, sc.sequences_count)

    cnn_runs, cnn_predictions = {}, {}
    for recipe, (_, extra) in RECIPES.items():
        name = f"yolo-{recipe}"
        cnn_runs[recipe] = fit(s, name, sc.cnn_train_config, pairs, sc.cnn_max_epochs, extra)
        cnn_predictions[recipe] = predict(s, name, cnn_runs[recipe])
    chosen = min(cnn_runs, key=lambda r: run_summary(cnn_runs[r])["best_val_rmse_m"])
    cnn_run = cnn_runs[chosen]

    # Beyond the thesis, the 6-DoF row: the same CNN with attitude and σ heads, predicted on
    # every split so that the evaluation fits σ's temperature on the validation split.
    pose = []
    if sc.pose_train_config and s.pose:
        pose_run = fit(s, "yolo-pose", sc.pose_train_config, pairs, sc.pose_max_epochs)
        every_split = ["--data.init_args.predict_split", "all"]
        pose = [(POSE_LABEL, predict(s, "yolo-pose", pose_run, every_split))]

    # "CNN on the last frame": the CNN the CNN-LSTM starts from, on the same sequences.
    last_frame = predict(
        s,
        "cnn-last-frame",
        cnn_run,
        [
            "--data.init_args.root", str(sequences),
            "--data.init_args.dataset_name", dataset_name(sequences),
            "--data.init_args.last_frame_only", "true",
            "--data.init_args.predict_split", "test",
            "--data.init_args.mirror", "false",
        ],
    )  # fmt: skip
    lstm_extra = ["--model.init_args.cnn_checkpoint", str(best_checkpoint(cnn_run))]
    lstm_run = fit(
        s, "cnn-lstm", sc.rnn_train_config, sequences, sc.rnn_max_epochs,
        [*lstm_extra, *sc.rnn_extra],
    )  # fmt: skip
    lstm = predict(s, "cnn-lstm", lstm_run)
    sgbm_pairs = classical(s, pairs, "classical-pairs")
    sgbm_sequences = classical(s, sequences, "classical-sequences", last_frames=True)

    # The learning curve, with the chosen recipe: the same validation and test splits.
    curve_runs, curve_predictions = {1.0: cnn_run}, {1.0: cnn_predictions[chosen]}
    for fraction in sc.learning_curve_fractions:
        name = f"yolo-{chosen}-train{fraction:.4f}"
        extra = [*RECIPES[chosen][1], "--data.init_args.train_fraction", repr(fraction)]
        curve_runs[fraction] = fit(s, name, sc.cnn_train_config, pairs, sc.cnn_max_epochs, extra)
        curve_predictions[fraction] = predict(s, name, curve_runs[fraction])

    pair_report = evaluate(
        s,
        pairs,
        [
            *[(RECIPES[r][0], cnn_predictions[r]) for r in RECIPES],
            (CLASSICAL_LABEL, sgbm_pairs),
            *[(curve_label(f), curve_predictions[f]) for f in sc.learning_curve_fractions],
            *pose,
        ],
    )
    sequence_report = evaluate(
        s,
        sequences,
        [
            ("CNN-LSTM Transfer-train", lstm),
            ("CNN on the last frame", last_frame),
            ("SGBM + ICP, last frame", sgbm_sequences),
        ],
    )
    return write_report(
        s, pairs, sequences, pair_report, sequence_report, cnn_runs, chosen, curve_runs
    )


def curve_label(fraction: float) -> str:
    return f"YOLO-inspired CNN, {fraction:g} of train"


def confident_only(predictions: Path) -> dict:
    """SGBM + ICP's metrics over the pairs it does not flag ``low_confidence`` itself (too few
    sensed points, or a fit turned beyond the rotation noise), and how many it flags: where
    the classical pipeline is strong and how often it knows it is not."""
    from stereo_lightning.evaluation.metrics import position_metrics
    from stereo_lightning.evaluation.predictions import flag_columns, read_predictions

    found = read_predictions(predictions, CLASSICAL_LABEL)
    flags = flag_columns(predictions, ("low_confidence", "failed"))
    flagged = flags["low_confidence"].astype(bool)
    kept = (
        position_metrics(found.predicted[~flagged], found.true[~flagged])
        if (~flagged).any()
        else {}
    )
    return {"flagged": int(flagged.sum()), "failed": int(flags["failed"].sum()), **kept}


def write_report(
    s, pairs, sequences, pair_report, sequence_report, cnn_runs, chosen, curve_runs
) -> dict:
    from stereo_lightning.machine.hardware import cpu_model

    recipes = {r: model_row(pair_report, RECIPES[r][0]) for r in cnn_runs}
    recipe_runs = {r: run_summary(d) for r, d in cnn_runs.items()}
    yolo = recipes[chosen]
    sgbm = model_row(pair_report, CLASSICAL_LABEL)
    sgbm_confident = confident_only(s.out / "predictions" / "classical-pairs.parquet")
    lstm = model_row(sequence_report, "CNN-LSTM Transfer-train")
    last = model_row(sequence_report, "CNN on the last frame")
    sgbm_last = model_row(sequence_report, "SGBM + ICP, last frame")
    runs = {f: run_summary(d) for f, d in curve_runs.items()}
    lstm_summary = run_summary(s.runs / "cnn-lstm" / RUN_VERSION)
    train_pairs = split_size(pairs, "train")
    points, curve_rows = [], []
    for fraction in sorted(curve_runs):
        label = RECIPES[chosen][0] if fraction == 1.0 else curve_label(fraction)
        size = train_pairs if fraction == 1.0 else max(1, round(train_pairs * fraction))
        row = model_row(pair_report, label)
        points.append((size, row["rmse_m"]))
        curve_rows.append((size, row, runs[fraction]))
    curve = fit_learning_curve(points, THESIS_M["yolo"])
    curve["interval"] = learning_curve_interval(s, chosen, sorted(curve_runs), points)
    plot_learning_curve(points, curve, sgbm["rmse_m"], s.out / "learning_curve.png")
    precision = runs[1.0]["precision"]
    cpu = cpu_model()

    confident_rows = []
    if sgbm_confident.get("count"):
        label = f"SGBM + ICP, the {sgbm_confident['count']} pairs it does not flag"
        confident_rows.append((label, sgbm_confident, "—"))
    pair_table = table(
        [
            *[(RECIPES[r][0], recipes[r], THESIS_TEXT["yolo"]) for r in cnn_runs],
            (CLASSICAL_LABEL, sgbm, THESIS_TEXT["classical"]),
            *confident_rows,
        ]
    )
    flag_text = (
        f"SGBM + ICP flags {sgbm_confident['flagged']} of {sgbm['count']} test pairs "
        f"low-confidence ({sgbm_confident['failed']} with too few sensed points for any fit, "
        "predicted at the range's centre on the optical axis); every flagged pair still counts "
        "in its RMSE, as in the thesis's metric. The last row leaves them out, to show what the "
        "pipeline does where it trusts itself; it is not comparable with the CNN's rows."
    )
    selection = ", ".join(
        f"{r} {cm(recipe_runs[r]['best_val_rmse_m'])} cm at epoch {recipe_runs[r]['best_epoch']}"
        for r in cnn_runs
    )
    sequence_table = table(
        [
            ("CNN-LSTM Transfer-train", lstm, THESIS_TEXT["cnn_lstm"]),
            ("CNN on the last frame", last, THESIS_TEXT["cnn_last_frame"]),
            ("SGBM + ICP, last frame", sgbm_last, THESIS_TEXT["classical"]),
        ]
    )
    curve_lines = "\n".join(
        f"| {n:,} | {cm(row['rmse_m'])} | "
        + " / ".join(cm(row[f"rmse_{a}_m"]) for a in "xyz")
        + f" | {cm(row['median_m'])} | {cm(run['best_val_rmse_m'])} | {run['best_epoch']} |"
        for n, row, run in curve_rows
    )
    if curve["exponent"] is None:
        curve_text = "Too few points to fit a curve."
    else:
        reach = curve["size_at_target"]
        reach_text = f"{reach:,.0f} training pairs" if reach else "never (the curve does not fall)"
        curve_text = (
            f"Fitted exponent **{curve['exponent']:.2f}** (RMSE ∝ n^b over {len(points)} sizes); "
            f"extrapolated, the thesis's 8.36 cm would need {reach_text} "
            f"(the thesis trained on {TRAINING_PAIRS:,})."
        )
        if curve["interval"]:
            (low, high), (near, far) = curve["interval"]["exponent"], curve["interval"][
                "size_at_target"]  # fmt: skip
            curve_text += (
                f" 90 % bootstrap interval over the test pairs (resampled together for every "
                f"size): exponent [{low:.2f}, {high:.2f}], size for 8.36 cm "
                f"[{near:,.0f}, {far:,.0f}] pairs."
            )
    sequence_verdict = verdict(
        lstm["rmse_m"], last["rmse_m"], "The Transfer-train CNN-LSTM", "the CNN on the last frame"
    )
    pose = pose_summary(pair_report)
    pose_text = pose_section(pose) if pose else ""
    total_minutes = sum(s.timings.values()) / 60
    step_times = ", ".join(f"{k} {v / 60:.1f} min" for k, v in s.timings.items()) or "none"
    text = f"""# make reproduce — SCALE={s.scale_name}{"" if s.seed is None else f", SEED={s.seed}"}

Machine: {cpu}, training precision `{precision}`. Datasets: `{pairs.name}`
({split_size(pairs, "train"):,} train / {split_size(pairs, "val"):,} val /
{split_size(pairs, "test"):,} test pairs) and `{sequences.name}`
({split_size(sequences, "train"):,} / {split_size(sequences, "val"):,} /
{split_size(sequences, "test"):,} sequences), 320×180, the thesis's split fractions. Every
number below is on the test split, touched only after model selection on the validation split.
How the variant, the recipe and the scale were chosen: `docs/reproduction.md`.

## Single pairs: the CNN against classical stereo

{pair_table}

{verdict(yolo["rmse_m"], sgbm["rmse_m"], f"The YOLO-inspired CNN ({chosen} recipe)", "SGBM + ICP")}
The recipe was chosen on the validation split (best validation RMSE: {selection});
the CNN-LSTM and the learning curve use it. The thesis recipe alone:
{cm(recipes["thesis"]["rmse_m"])} cm against SGBM + ICP's {cm(sgbm["rmse_m"])} cm.

{flag_text}
{pose_text}
## Sequences: the CNN-LSTM against its own CNN

{sequence_table}

{sequence_verdict}
Best epoch {lstm_summary["best_epoch"]} (validation RMSE {cm(lstm_summary["best_val_rmse_m"])} cm).
"CNN on the last frame" is the CNN the CNN-LSTM was initialised from, run on the fourth frame
of each test sequence: what the recurrent head has to beat.

## Learning curve

| training pairs | test RMSE cm | x / y / z cm | median cm | best val RMSE cm | best epoch |
|---|---|---|---|---|---|
{curve_lines}

{curve_text} ![learning curve](learning_curve.png)

Per-dataset reports (range bands, disparity-pixel errors, residual plots):
[{pairs.name}]({pairs.name}/report.md), [{sequences.name}]({sequences.name}/report.md).
Step times (summed over every invocation that ran them; {total_minutes:.0f} min in all):
{step_times}.
"""
    s.out.mkdir(parents=True, exist_ok=True)
    (s.out / "report.md").write_text(text)
    result = {
        "scale": s.scale_name,
        "seed": s.seed,
        "machine": cpu,
        "precision": precision,
        "pairs": {
            "dataset": pairs.name,
            "chosen_recipe": chosen,
            "yolo": yolo,
            "yolo_by_recipe": recipes,
            "sgbm_icp": sgbm,
            "sgbm_icp_unflagged": sgbm_confident,
        },
        "sequences": {
            "dataset": sequences.name,
            "cnn_lstm": lstm,
            "cnn_last_frame": last,
            "sgbm_icp_last_frame": sgbm_last,
        },
        "learning_curve": {"points": points, **curve},
        "pose": pose,
        "runs": {
            "yolo_by_recipe": recipe_runs,
            "learning_curve": {str(k): v for k, v in runs.items()},
            "cnn_lstm": lstm_summary,
        },
        "thesis_m": THESIS_M,
        "timings_s": s.timings,
        "total_minutes": total_minutes,
    }
    (s.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def model_entry(report: dict, label: str) -> dict | None:
    return next((m for m in report["models"] if m["label"] == label), None)


def pose_summary(pair_report: dict) -> dict | None:
    """The 6-DoF row's attitude and calibration beside SGBM + ICP's attitude."""
    pose = model_entry(pair_report, POSE_LABEL)
    if pose is None or "attitude" not in pose:
        return None
    sgbm = model_entry(pair_report, CLASSICAL_LABEL) or {}
    calibration = pose.get("calibration", {})
    return {
        "position": pose["overall"],
        "attitude": pose["attitude"],
        "zero_rotation": pose["zero_rotation"],
        "icp_attitude": sgbm.get("attitude"),
        "calibration_raw": calibration.get("raw"),
        "calibration": calibration.get("calibrated") or calibration.get("raw"),
    }


def pose_section(pose: dict) -> str:
    a, zero, icp = pose["attitude"], pose["zero_rotation"], pose["icp_attitude"]

    def row(label, m):
        angles = " / ".join(f"{m[f'{n}_rmse_deg']:.2f}" for n in ("roll", "pitch", "yaw"))
        return (
            f"| {label} | {m['rotation_rmse_deg']:.2f} | {m['rotation_median_deg']:.2f} | "
            f"{m['rotation_p95_deg']:.2f} | {angles} |"
        )

    rows = [row("CNN + attitude head", a), row("predicting zero rotation", zero)]
    if icp:
        rows.append(row("SGBM + ICP (its fit's rotation)", icp))
    lines = [
        "",
        "## Beyond the thesis: attitude and uncertainty (6-DoF row)",
        "",
        "The same YOLO-inspired CNN with a 6-D rotation head and a per-axis σ head on its last "
        f"hidden layer; its position RMSE is {cm(pose['position']['rmse_m'])} cm (table above).",
        "",
        "| attitude (test) | geodesic RMSE ° | median ° | p95 ° | roll / pitch / yaw RMSE ° |",
        "|---|---|---|---|---|",
        *rows,
    ]
    raw, calibrated = pose["calibration_raw"], pose["calibration"]
    if raw:
        lines += [
            "",
            "| σ (test) | temperature | within 1σ | within 2σ | NLL |",
            "|---|---|---|---|---|",
        ]
        for label, c in (("as predicted", raw), ("calibrated on validation", calibrated)):
            lines.append(
                f"| {label} | {c['temperature']:.2f} | {100 * c['coverage_1sigma']:.1f} % | "
                f"{100 * c['coverage_2sigma']:.1f} % | {c['nll']:.3f} |"
            )
        lines.append("\nA calibrated Gaussian σ covers 68.3 % at 1σ and 95.4 % at 2σ.")
    return "\n".join(lines) + "\n"


def split_size(data: Path, split: str) -> int:
    """Samples (sequences for a sequence set) of one split, from the manifest."""
    from stereo_lightning.dataset import Dataset

    table = Dataset(data).manifest(["sample_id", "sequence_id", "split"])
    names = table["split"].to_pylist()
    ids = [
        s for s, name in zip(table["sequence_id"].to_pylist(), names, strict=True) if name == split
    ]
    return len(set(ids))


def benchmark_records(result: dict) -> list[dict]:
    from stereo_lightning.machine.benchrecord import record

    command = "make reproduce" + (
        f" SCALE={result['scale']}" if result["scale"] != "medium" else ""
    )
    precision = result["precision"]
    values = [
        ("reproduce_yolo_test_rmse_m", result["pairs"]["yolo"]["rmse_m"], "m"),
        ("reproduce_sgbm_icp_test_rmse_m", result["pairs"]["sgbm_icp"]["rmse_m"], "m"),
        ("reproduce_yolo_test_median_m", result["pairs"]["yolo"]["median_m"], "m"),
        ("reproduce_sgbm_icp_test_median_m", result["pairs"]["sgbm_icp"]["median_m"], "m"),
        ("reproduce_cnn_lstm_test_rmse_m", result["sequences"]["cnn_lstm"]["rmse_m"], "m"),
        (
            "reproduce_cnn_last_frame_test_rmse_m",
            result["sequences"]["cnn_last_frame"]["rmse_m"],
            "m",
        ),
        ("reproduce_learning_curve_exponent", result["learning_curve"]["exponent"], "1"),
        *[
            (f"reproduce_learning_curve_exponent_{end}", value, "1")
            for end, value in zip(
                ("low", "high"),
                (result["learning_curve"].get("interval") or {}).get("exponent", ()),
                strict=False,
            )
        ],
        (
            "reproduce_thesis_size_pairs_needed",
            result["learning_curve"].get("size_at_target"),
            "pairs",
        ),
        *[
            (f"reproduce_yolo_{recipe}_recipe_test_rmse_m", row["rmse_m"], "m")
            for recipe, row in result["pairs"].get("yolo_by_recipe", {}).items()
        ],
    ]
    pose = result.get("pose")
    if pose:
        values += [
            ("reproduce_pose_rotation_error_deg", pose["attitude"]["rotation_rmse_deg"], "deg"),
            (
                "reproduce_pose_zero_rotation_error_deg",
                pose["zero_rotation"]["rotation_rmse_deg"],
                "deg",
            ),
            (
                "reproduce_icp_rotation_error_deg",
                (pose["icp_attitude"] or {}).get("rotation_rmse_deg"),
                "deg",
            ),
        ]
        if pose["calibration"]:
            values += [
                ("reproduce_pose_coverage_1sigma", pose["calibration"]["coverage_1sigma"], "1"),
                ("reproduce_pose_coverage_2sigma", pose["calibration"]["coverage_2sigma"], "1"),
            ]
    return [
        record(name, value, unit, command, precision=precision)
        for name, value, unit in values
        if value is not None
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.pipelines.reproduce"),
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("--scale", default="medium", choices=sorted(SCALES))
    parser.add_argument("--seed", type=int, help="the datasets' seed (default: the configs')")
    parser.add_argument("--out", type=Path, help="report folder (default reports/reproduce…)")
    parser.add_argument("--runs", type=Path, help="training runs (default runs/reproduce…)")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--workers", type=int, default=2, help="render processes")
    parser.add_argument("--bench-out", type=Path, help="merge the headline figures into this")
    parser.add_argument(
        "--pose",
        action="store_true",
        help="add the 6-DoF row beyond the thesis: the CNN with attitude and σ heads "
        "(about 35 more minutes at SCALE=medium on the AMX machine)",
    )
    args = parser.parse_args(argv)
    tag = "" if args.scale == "medium" and args.seed is None else f"-{args.scale}"
    tag += "" if args.seed is None else f"-seed{args.seed}"
    s = Settings(
        args.scale,
        SCALES[args.scale],
        args.seed,
        args.out or REPO / "reports" / f"reproduce{tag}",
        args.runs or REPO / "runs" / f"reproduce{tag}",
        args.datasets,
        args.workers,
        pose=args.pose,
    )
    started = time.perf_counter()
    result = reproduce(s)
    if args.bench_out:
        from stereo_lightning.machine.benchrecord import emit

        emit(benchmark_records(result), args.bench_out)
    minutes = (time.perf_counter() - started) / 60
    print(f"[{PROGRAM}] done in {minutes:.1f} min; report: {s.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

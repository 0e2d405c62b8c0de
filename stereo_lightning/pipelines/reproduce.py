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

from stereo_lightning.console import program
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.machine.joblock import held
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.reproduce_report import (
    THESIS_M,
    curve_id,
    curve_label,
    format_report,
    label_of,
    plot_learning_curve,
)
from stereo_lightning.pipelines.steps import (
    REPO,
    classical_command,
    evaluate_command,
    fit_command,
    newest,
    predict_command,
    predictions_current,
    render_args,
    run_step,
)

PROGRAM = "reproduce"
RUN_VERSION = "run"  # one fixed run folder per model, so a rerun continues it
FIT_DONE = "fit.done"


@dataclass(frozen=True)
class Scale:
    """What one SCALE renders and trains: render configs (configs/render/<name>.yaml) and
    training recipes (configs/train/model/<recipe>.yaml). Counts of None keep the render
    config's."""

    pairs_config: str
    sequences_config: str
    cnn_recipe: str
    rnn_recipe: str
    pairs_count: int | None = None
    sequences_count: int | None = None
    cnn_max_epochs: int = 100
    rnn_max_epochs: int = 100
    patience_epochs: int = 20
    learning_curve_fractions: tuple[float, ...] = (1 / 16, 1 / 4)
    rnn_extra: tuple[str, ...] = ()
    pose_recipe: str | None = None  # the 6-DoF row: position, attitude and σ
    pose_max_epochs: int = 100
    keypoint_recipe: str | None = None  # beyond the thesis: key points and the hybrid
    keypoint_max_epochs: int = 100


SCALES = {
    # 5,000 pairs (3,251 train) and 1,500 sequences (1,147 train) at 320×180. To fit two
    # CNN recipes, the learning curve and the CNN-LSTM into about 2 hours on 2 cores, fits
    # stop after 10 epochs without a better validation RMSE (the thesis: 20) and at 40 epochs
    # (CNN) or 12 (CNN-LSTM: 3 with its CNN frozen, then 2.5 min an epoch on the AMX
    # machine); docs/reproduction.md says what that costs.
    "medium": Scale(
        "cnn-12-20-bg-rot-boom-medium",
        "rnn-12-20-medium",
        "yolo",
        "transfer-train-warmup",
        pose_recipe="pose-yolo",
        pose_max_epochs=30,  # the allocentric head still improved at epoch 14 of 20 (docs/pose.md)
        keypoint_recipe="keypoint",
        keypoint_max_epochs=60,  # early stopping chose epoch 24 of 35 on all 3,251 pairs
        cnn_max_epochs=40,
        rnn_max_epochs=12,
        patience_epochs=10,
    ),
    # Minutes, for tests: the pipeline, not the numbers.
    "small": Scale(
        "cnn-12-20-bg-rot-boom-small",
        "rnn-12-20-small",
        "yolo-quick",
        "transfer-train-warmup-quick",
        pose_recipe="pose-yolo-quick",
        pose_max_epochs=2,
        keypoint_recipe="keypoint-quick",
        keypoint_max_epochs=2,
        pairs_count=96,
        sequences_count=40,
        cnn_max_epochs=2,
        rnn_max_epochs=2,
        patience_epochs=2,
        learning_curve_fractions=(1 / 4,),
        rnn_extra=("--model.init_args.cnn_warmup_epochs", "1"),
    ),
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
    keypoints: bool = False  # key points and the hybrid (make reproduce KEYPOINTS=1)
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
    with held(out, f"render {out.name}", s.program):
        step(s, f"render {out.name}", args, f"render-{out.name}")
    return out


def fit(s: Settings, name: str, recipe: str, data: Path, epochs: int, extra=()) -> Path:
    """Fit one recipe (configs/train/model/<recipe>.yaml) on ``data`` into runs/<name>/run;
    continues from last.ckpt after a kill. Returns the run folder."""
    run_dir = s.runs / name / RUN_VERSION
    if (run_dir / FIT_DONE).exists():
        return run_dir
    with held(s.runs / name, f"train {name}", s.program):
        if not (run_dir / FIT_DONE).exists():  # the job that held it may have finished it
            _fit_while_held(s, name, recipe, data, epochs, extra)
    return run_dir


def _fit_while_held(s: Settings, name: str, recipe: str, data: Path, epochs: int, extra=()) -> None:
    run_dir = s.runs / name / RUN_VERSION
    patience = ["--early_stopping.patience_epochs", str(s.scale.patience_epochs)]
    args = fit_command(
        f"configs/train/model/{recipe}.yaml", data, save_dir=s.runs, name=name, version=RUN_VERSION,
        dataset_name=dataset_name(data), max_epochs=epochs, extra=[*patience, *extra],
    )  # fmt: skip
    last = run_dir / "checkpoints" / "last.ckpt"
    if last.exists():
        args += ["--ckpt_path", str(last)]
        # A fit continued on the other machine type keeps the precision it began with (the
        # default follows the CPU: bf16 with AMX, fp32 without), so one run is one precision.
        began = saved_precision(run_dir)
        args += [] if began is None else ["--trainer.precision", began]
    step(s, f"train {name}", args, f"fit-{name}")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / FIT_DONE).write_text(time.strftime("%Y-%m-%dT%H:%M:%S\n"))


def saved_precision(run_dir: Path) -> str | None:
    """The trainer precision a run folder's saved config records, if it has one."""
    import yaml

    path = run_dir / "config.yaml"
    if not path.is_file():
        return None
    precision = (yaml.safe_load(path.read_text()).get("trainer") or {}).get("precision")
    return None if precision is None else str(precision)


def best_checkpoint(run_dir: Path) -> Path:
    return newest("checkpoints/best_*.ckpt", run_dir)


def predict(s: Settings, name: str, run_dir: Path, extra=()) -> Path:
    """Predictions of the run's best checkpoint (its own test split unless ``extra`` says)."""
    predictions = s.out / "predictions" / f"{name}.parquet"
    checkpoint = best_checkpoint(run_dir)
    if predictions_current(predictions, checkpoint):
        return predictions
    args = predict_command(checkpoint, None, None, predictions, s.out / "predict" / name, True)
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


def evaluate(s: Settings, data: Path, entries: list[tuple[str, Path]], extra=()) -> dict:
    out = s.out / data.name
    args = evaluate_command(data, out, entries, extra=extra)
    step(s, f"evaluate on {data.name}", args, f"evaluate-{data.name}")
    return json.loads((out / "report.json").read_text())


def dataset_name(data: Path) -> str:
    return json.loads((Path(data) / "dataset.json").read_text())["name"]


# -- what the runs say ---------------------------------------------------------------------------
def last_frame_args(sequences: Path, split: str = "test") -> list[str]:
    """predict's overrides that run a pair model on the last frame of each sequence of
    ``split`` (the frame the CNN-LSTM is scored on)."""
    return [
        "--data.init_args.root", str(sequences),
        "--data.init_args.dataset_name", dataset_name(sequences),
        "--data.init_args.last_frame_only", "true",
        "--data.init_args.predict_split", split,
    ]  # fmt: skip


NO_MIRROR = ["--data.init_args.mirror", "false"]  # a mirroring CNN predicts on the frames as seen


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


def model_entry(report: dict, row_id: str) -> dict | None:
    """The evaluation report's row of ``row_id`` (reproduce_report.ROW_LABELS)."""
    return next((m for m in report["models"] if m["label"] == label_of(row_id)), None)


def model_row(report: dict, row_id: str) -> dict:
    return model_entry(report, row_id)["overall"]


# -- the whole job -------------------------------------------------------------------------------
# The CNN recipes trained at every scale: the thesis's, and the same with left–right mirroring
# (stereo_lightning.data.datamodules.mirror_left_right), which doubles what the train split
# shows the network and keeps every label exact. The CNN-LSTM starts from the one with the
# lower validation RMSE; the test split only reports.
POSE_LABEL = label_of("pose")
RECIPES = {
    "thesis": (label_of("yolo-thesis"), ()),
    "mirror": (label_of("yolo-mirror"), ("--data.init_args.mirror", "true")),
}


def reproduce(s: Settings) -> dict:
    sc = s.scale
    pairs = render(s, sc.pairs_config, sc.pairs_count)
    sequences = render(s, sc.sequences_config, sc.sequences_count)

    cnn_runs, cnn_predictions = {}, {}
    for recipe, (_, extra) in RECIPES.items():
        name = f"yolo-{recipe}"
        cnn_runs[recipe] = fit(s, name, sc.cnn_recipe, pairs, sc.cnn_max_epochs, extra)
        cnn_predictions[recipe] = predict(s, name, cnn_runs[recipe])
    chosen = min(cnn_runs, key=lambda r: run_summary(cnn_runs[r])["best_val_rmse_m"])
    cnn_run = cnn_runs[chosen]

    # Beyond the thesis, the 6-DoF row: the same CNN with attitude and σ heads, predicted on
    # every split so that the evaluation fits σ's temperature on the validation split.
    pose = []
    if sc.pose_recipe and s.pose:
        pose_run = fit(s, "yolo-pose", sc.pose_recipe, pairs, sc.pose_max_epochs)
        every_split = ["--data.init_args.predict_split", "all"]
        pose = [(POSE_LABEL, predict(s, "yolo-pose", pose_run, every_split))]

    # "CNN on the last frame": the CNN the CNN-LSTM starts from, on the same sequences.
    last_frame = predict(s, "cnn-last-frame", cnn_run, [*last_frame_args(sequences), *NO_MIRROR])
    lstm_extra = ["--model.init_args.cnn_checkpoint", str(best_checkpoint(cnn_run))]
    lstm_run = fit(
        s, "cnn-lstm", sc.rnn_recipe, sequences, sc.rnn_max_epochs,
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
        curve_runs[fraction] = fit(s, name, sc.cnn_recipe, pairs, sc.cnn_max_epochs, extra)
        curve_predictions[fraction] = predict(s, name, curve_runs[fraction])

    pair_report = evaluate(
        s,
        pairs,
        [
            *[(label_of(f"yolo-{r}"), cnn_predictions[r]) for r in RECIPES],
            (label_of("sgbm-icp"), sgbm_pairs),
            *[(curve_label(f), curve_predictions[f]) for f in sc.learning_curve_fractions],
            *pose,
        ],
    )
    sequence_report = evaluate(
        s,
        sequences,
        [
            (label_of("cnn-lstm"), lstm),
            (label_of("cnn-last-frame"), last_frame),
            (label_of("sgbm-icp-last-frame"), sgbm_sequences),
        ],
    )
    result = build_results(
        s, pairs, sequences, pair_report, sequence_report, cnn_runs, chosen, curve_runs
    )
    if s.keypoints and sc.keypoint_recipe:
        result["keypoints"] = beyond_the_thesis(
            s, cnn_predictions[chosen], sequences, (sgbm_pairs, sgbm_sequences)
        )
    write_report(s, result)
    return result


def beyond_the_thesis(s: Settings, cnn_predictions: Path, sequences: Path, sgbm) -> dict:
    """The stereo key-point model on the whole train split, the hybrid from it and from the
    chosen CNN, on the test pairs and the sequences' last frames (pipelines.keypoints),
    scored apart so that the thesis's rows keep their own σ calibration. Its steps' report
    folder is ``keypoints/`` under this one; its runs sit beside the CNNs'."""
    from dataclasses import replace

    from stereo_lightning.pipelines.keypoints import run

    beside = replace(s, out=s.out / "keypoints", timings={})
    return run(beside, 1.0, cnn_predictions, sequences, sgbm)


def confident_only(predictions: Path) -> dict:
    """SGBM + ICP's metrics over the pairs it does not flag ``low_confidence`` itself (too few
    sensed points, or a fit turned beyond the rotation noise), and how many it flags: where
    the classical pipeline is strong and how often it knows it is not."""
    from stereo_lightning.evaluation.metrics import position_metrics
    from stereo_lightning.evaluation.predictions import flag_columns, read_predictions

    found = read_predictions(predictions, label_of("sgbm-icp"))
    flags = flag_columns(predictions, ("low_confidence", "failed"))
    flagged = flags["low_confidence"].astype(bool)
    kept = (
        position_metrics(found.predicted[~flagged], found.true[~flagged])
        if (~flagged).any()
        else {}
    )
    return {"flagged": int(flagged.sum()), "failed": int(flags["failed"].sum()), **kept}


def build_results(
    s, pairs, sequences, pair_report, sequence_report, cnn_runs, chosen, curve_runs
) -> dict:
    """Everything the report says, as data (``report.json``): each model's test metrics by
    short id, the runs' best epochs, the learning curve's fit and interval, split sizes and
    step times. Reads the run folders and prediction files; formats nothing."""
    from stereo_lightning.machine.hardware import cpu_model

    recipes = {r: model_row(pair_report, f"yolo-{r}") for r in cnn_runs}
    runs = {f: run_summary(d) for f, d in curve_runs.items()}
    train_pairs = split_size(pairs, "train")
    rows = []
    for fraction in sorted(curve_runs):
        size = train_pairs if fraction == 1.0 else max(1, round(train_pairs * fraction))
        row_id = f"yolo-{chosen}" if fraction == 1.0 else curve_id(fraction)
        metrics = model_row(pair_report, row_id)
        rows.append(
            {"pairs": size, "fraction": fraction, "metrics": metrics, "run": runs[fraction]}
        )
    points = [(row["pairs"], row["metrics"]["rmse_m"]) for row in rows]
    curve = fit_learning_curve(points, THESIS_M["yolo"])
    curve["interval"] = learning_curve_interval(s, chosen, sorted(curve_runs), points)

    def splits(data):
        return {name: split_size(data, name) for name in ("train", "val", "test")}

    return {
        "scale": s.scale_name,
        "seed": s.seed,
        "machine": cpu_model(),
        "precision": runs[1.0]["precision"],
        "pairs": {
            "dataset": pairs.name,
            "splits": splits(pairs),
            "chosen_recipe": chosen,
            "yolo": recipes[chosen],
            "yolo_by_recipe": recipes,
            "sgbm_icp": model_row(pair_report, "sgbm-icp"),
            "sgbm_icp_unflagged": confident_only(s.out / "predictions" / "classical-pairs.parquet"),
        },
        "sequences": {
            "dataset": sequences.name,
            "splits": splits(sequences),
            "cnn_lstm": model_row(sequence_report, "cnn-lstm"),
            "cnn_last_frame": model_row(sequence_report, "cnn-last-frame"),
            "sgbm_icp_last_frame": model_row(sequence_report, "sgbm-icp-last-frame"),
        },
        "learning_curve": {"points": points, "rows": rows, **curve},
        "pose": pose_summary(pair_report),
        "runs": {
            "yolo_by_recipe": {r: run_summary(d) for r, d in cnn_runs.items()},
            "learning_curve": {str(k): v for k, v in runs.items()},
            "cnn_lstm": run_summary(s.runs / "cnn-lstm" / RUN_VERSION),
        },
        "thesis_m": THESIS_M,
        "timings_s": dict(s.timings),
        "total_minutes": sum(s.timings.values()) / 60,
    }


def write_report(s: Settings, result: dict) -> None:
    """report.md, report.json and the learning-curve figure into the report folder."""
    s.out.mkdir(parents=True, exist_ok=True)
    curve = result["learning_curve"]
    classical_m = result["pairs"]["sgbm_icp"]["rmse_m"]
    plot_learning_curve(curve["points"], curve, classical_m, s.out / "learning_curve.png")
    (s.out / "report.md").write_text(format_report(result))
    (s.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")


def pose_summary(pair_report: dict) -> dict | None:
    """The 6-DoF row's attitude and calibration beside SGBM + ICP's attitude."""
    pose = model_entry(pair_report, "pose")
    if pose is None or "attitude" not in pose:
        return None
    sgbm = model_entry(pair_report, "sgbm-icp") or {}
    calibration = pose.get("calibration", {})
    return {
        "position": pose["overall"],
        "attitude": pose["attitude"],
        "zero_rotation": pose["zero_rotation"],
        "icp_attitude": sgbm.get("attitude"),
        "calibration_raw": calibration.get("raw"),
        "calibration": calibration.get("calibrated") or calibration.get("raw"),
    }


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
        # Its own three-size curve; make curve's five sizes and seeds own the plain names.
        ("reproduce_curve3_exponent", result["learning_curve"]["exponent"], "1"),
        *[
            (f"reproduce_curve3_exponent_{end}", value, "1")
            for end, value in zip(
                ("low", "high"),
                (result["learning_curve"].get("interval") or {}).get("exponent", ()),
                strict=False,
            )
        ],
        (
            "reproduce_curve3_thesis_size_pairs_needed",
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
    records = [
        record(name, value, unit, command, precision=precision)
        for name, value, unit in values
        if value is not None
    ]
    if result.get("keypoints"):
        from stereo_lightning.pipelines.keypoints import benchmark_records as keypoint_records

        records += keypoint_records(result["keypoints"], command + " KEYPOINTS=1")
    return records


@exit_on_input_error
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
        "--keypoints",
        action="store_true",
        help="add the stereo key-point model and the hybrid beyond the thesis (about 110 more "
        "minutes at SCALE=medium on the 2-core AMD EPYC)",
    )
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
        keypoints=args.keypoints,
    )
    refuse_destructive_output(s.out, folder=True)  # the report folder, before any step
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

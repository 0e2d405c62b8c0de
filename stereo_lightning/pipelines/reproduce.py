"""`make reproduce`: the largest reproduction of the thesis this CPU can make, in one command.

Renders a 12–20 m single-pair set (ground, rotation noise, boom) and a 12–20 m sequence set;
trains the YOLO-inspired CNN with early stopping, on all of the train split and on 1/16 and 1/4
of it (the learning curve); trains a Transfer-train CNN-LSTM from the best CNN; runs SGBM + ICP
on the same test splits; scores "CNN on the last frame" of each test sequence beside the
CNN-LSTM; and writes ``report.md`` and ``report.json`` with the thesis's numbers beside ours.

Every step is a public command run as a child process, skipped when its result exists and
continued when a kill stopped it (``pipelines.runs``): rerunning the same command after a kill,
at any point, continues where it stopped.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from stereo_lightning.console import job_parser
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.formatting import (
    POOLED_TO_EUCLIDEAN,
    THESIS_M,
    curve_id,
    curve_label,
    label_of,
)
from stereo_lightning.pipelines.keypoint_report import benchmark_records as keypoint_records
from stereo_lightning.pipelines.keypoint_runs import fit_keypoints
from stereo_lightning.pipelines.keypoint_runs import run as score_keypoints
from stereo_lightning.pipelines.reproduce_report import format_report, plot_learning_curve
from stereo_lightning.pipelines.runs import (
    NO_MIRROR,
    RECIPES,
    RUN_VERSION,
    SCALES,
    Settings,
    best_checkpoint,
    classical,
    evaluate,
    fit,
    last_frame_args,
    predict,
    render,
    run_summary,
    split_size,
)
from stereo_lightning.pipelines.scoring import fit_learning_curve
from stereo_lightning.pipelines.steps import REPO

PROGRAM = "reproduce"
POSE_LABEL = label_of("pose")


def learning_curve_interval(
    s: Settings, chosen: str, fractions, points, target_m: float = THESIS_M["yolo"]
) -> dict | None:  # fmt: skip
    """The exponent's and the size's at ``target_m`` 90 % intervals, from each curve point's
    test predictions (the same test pairs at every size); None if a file is missing."""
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
    found = curve_interval(sizes, distances, target_m)
    return {key: [float(v) for v in value] for key, value in found.items()}


def curve3_size_values(curve: dict) -> list[tuple[str, float | None, str]]:
    """The three-size curve's size at the thesis's figure: its interval's ends, and the size
    and its interval under the pooled per-coordinate reading (``curve["pooled"]``)."""
    stem = "reproduce_curve3_thesis_size_pairs_needed"
    bounds = (curve.get("interval") or {}).get("size_at_target") or ()
    pooled = curve.get("pooled") or {}
    return [
        *[(f"{stem}_{end}", v, "pairs") for end, v in zip(("low", "high"), bounds, strict=False)],
        (f"{stem}_pooled", pooled.get("size_at_target"), "pairs"),
        *[(f"{stem}_pooled_{end}", v, "pairs")
          for end, v in zip(("low", "high"), pooled.get("interval") or (), strict=False)],
    ]  # fmt: skip


def model_entry(report: dict, row_id: str) -> dict | None:
    """The evaluation report's row of ``row_id`` (formatting.ROW_LABELS)."""
    return next((m for m in report["models"] if m["label"] == label_of(row_id)), None)


def model_row(report: dict, row_id: str) -> dict:
    return model_entry(report, row_id)["overall"]


# -- the whole job -------------------------------------------------------------------------------
def reproduce(s: Settings) -> dict:
    sc = s.scale
    pairs = render(s, sc.pairs_config, sc.pairs_count)
    sequences = render(s, sc.sequences_config, sc.sequences_count)
    if s.keypoints and sc.keypoint_recipe:
        keypoints_first(s, pairs, sequences)
    thesis_pairs, thesis_sequences = thesis_renders(s, pairs, sequences)

    cnn_runs, cnn_predictions = {}, {}
    for recipe, (_, extra) in RECIPES.items():
        name = f"yolo-{recipe}"
        cnn_runs[recipe] = fit(s, name, sc.cnn_recipe, thesis_pairs, sc.cnn_max_epochs, extra)
        cnn_predictions[recipe] = predict(s, name, cnn_runs[recipe])
    chosen = min(cnn_runs, key=lambda r: run_summary(cnn_runs[r])["best_val_rmse_m"])
    cnn_run = cnn_runs[chosen]

    # Beyond the thesis, the 6-DoF row: the same CNN with attitude and σ heads, predicted on
    # every split so that the evaluation fits σ's temperature on the validation split.
    pose = []
    if sc.pose_recipe and s.pose:
        pose_run = fit(s, "yolo-pose", sc.pose_recipe, thesis_pairs, sc.pose_max_epochs)
        every_split = ["--data.init_args.predict_split", "all"]
        pose = [(POSE_LABEL, predict(s, "yolo-pose", pose_run, every_split))]

    # "CNN on the last frame": the CNN the CNN-LSTM starts from, on the same sequences.
    last_frame = predict(s, "cnn-last-frame", cnn_run,
                         [*last_frame_args(thesis_sequences), *NO_MIRROR])  # fmt: skip
    lstm_extra = ["--model.init_args.cnn_checkpoint", str(best_checkpoint(cnn_run))]
    lstm_run = fit(
        s, "cnn-lstm", sc.rnn_recipe, thesis_sequences, sc.rnn_max_epochs,
        [*lstm_extra, *sc.rnn_extra],
    )  # fmt: skip
    lstm = predict(s, "cnn-lstm", lstm_run)
    sgbm_pairs = classical(s, thesis_pairs, classical_name(thesis_pairs, pairs, "pairs"))
    sgbm_sequences = classical(s, thesis_sequences, classical_name(thesis_sequences, sequences,
                               "sequences"), last_frames=True)  # fmt: skip

    # The learning curve, with the chosen recipe: the same validation and test splits.
    curve_runs, curve_predictions = {1.0: cnn_run}, {1.0: cnn_predictions[chosen]}
    for fraction in sc.learning_curve_fractions:
        name = f"yolo-{chosen}-train{fraction:.4f}"
        extra = [*RECIPES[chosen][1], "--data.init_args.train_fraction", repr(fraction)]
        curve_runs[fraction] = fit(s, name, sc.cnn_recipe, thesis_pairs, sc.cnn_max_epochs, extra)
        curve_predictions[fraction] = predict(s, name, curve_runs[fraction])

    pair_report = evaluate(
        s,
        thesis_pairs,
        [
            *[(label_of(f"yolo-{r}"), cnn_predictions[r]) for r in RECIPES],
            (label_of("sgbm-icp"), sgbm_pairs),
            *[(curve_label(f), curve_predictions[f]) for f in sc.learning_curve_fractions],
            *pose,
        ],
    )
    sequence_report = evaluate(
        s,
        thesis_sequences,
        [
            (label_of("cnn-lstm"), lstm),
            (label_of("cnn-last-frame"), last_frame),
            (label_of("sgbm-icp-last-frame"), sgbm_sequences),
        ],
    )
    result = build_results(
        s, thesis_pairs, thesis_sequences, pair_report, sequence_report, cnn_runs, chosen,
        curve_runs,
    )  # fmt: skip
    if s.keypoints and sc.keypoint_recipe:
        result.update(keypoint_rows(s, cnn_predictions[chosen], pairs, sequences))
    write_report(s, result)
    return result


def thesis_renders(s: Settings, pairs: Path, sequences: Path) -> tuple[Path, Path]:
    """The sets the thesis's models train and are scored on: the scale's thesis renders where
    it names them (the thesis's image pipeline), else ``pairs`` and ``sequences``; the
    estimator beyond the thesis keeps the native renders it was fitted on."""
    sc = s.scale
    return (
        render(s, sc.thesis_pairs_config, sc.pairs_count) if sc.thesis_pairs_config else pairs,
        render(s, sc.thesis_sequences_config, sc.sequences_count)
        if sc.thesis_sequences_config else sequences,
    )  # fmt: skip


def keypoint_rows(
    s: Settings, cnn_predictions: Path | None, pairs: Path, sequences: Path
) -> dict:  # fmt: skip
    """The report's key-point parts (``keypoints``, and ``keypoints_finish`` where the scale
    finishes at another size), beside SGBM + ICP on the native pairs and sequences; with
    ``cnn_predictions`` (the chosen CNN's, at the end: the same poses as the thesis's
    renders) the hybrid started from them too."""
    native_sgbm = (
        classical(s, pairs, "classical-pairs"),
        classical(s, sequences, "classical-sequences", last_frames=True),
    )
    found = {"keypoints": beyond_the_thesis(s, cnn_predictions, sequences, native_sgbm)}
    if s.scale.keypoint_finish:
        found["keypoints_finish"] = finished_at(s, s.scale.keypoint_finish, sequences)
    return found


def classical_name(data: Path, native: Path, kind: str) -> str:
    """SGBM + ICP's predictions file name on ``data``: ``classical-<kind>`` on the scale's
    native render, named by the set on another (a file is reused by its name)."""
    return f"classical-{kind}" if data == native else f"classical-{data.name}"


def keypoints_first(s: Settings, pairs: Path, sequences: Path) -> None:
    """The estimator beyond the thesis, fitted and scored before the thesis's models, on the
    pairs and the sequences (tracked): the project ships it (scripts/ship_estimator.py reads
    these reports), and its records are merged at once. The rows that need the thesis's CNN
    join at the end, reusing every prediction made here."""
    fit_keypoints(replace(s, out=s.out / "keypoints", timings={}), 1.0)
    early = keypoint_rows(s, None, pairs, sequences)
    if s.bench_out is not None:
        from stereo_lightning.machine.benchrecord import emit

        emit(keypoint_part_records(early, reproduce_command(s.scale_name)), s.bench_out)


def beyond_the_thesis(s: Settings, cnn_predictions: Path, sequences: Path, sgbm) -> dict:
    """The stereo key-point model on the whole train split, the hybrid from it and from the
    chosen CNN, on the test pairs and the sequences' last frames (pipelines.keypoint_runs),
    scored apart so that the thesis's rows keep their own σ calibration. Its steps' report
    folder is ``keypoints/`` under this one; its runs sit beside the CNNs'."""
    beside = replace(s, out=s.out / "keypoints", timings={})
    return score_keypoints(beside, 1.0, cnn_predictions, sequences, sgbm)


def finished_at(s: Settings, finish: str, sequences: Path) -> dict:
    """The same key-point network (its fit reused) starting SGBM + ICP on the pairs' and the
    sequences' renders at ``finish`` (a key of pipelines.keypoint_runs.INPUT_SIZES), every
    row scored there: the most precise estimator, in ``keypoints/finish<size>/``."""
    beside = replace(s, out=s.out / "keypoints" / f"finish{finish}", timings={})
    return score_keypoints(beside, 1.0, None, sequences, finish=finish)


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
    from stereo_lightning.dataset import Dataset
    from stereo_lightning.dataset.card import rig_hfov_deg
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
    # The thesis's figure read as a pooled per-coordinate RMSE (docs/thesis.md §6).
    pooled = POOLED_TO_EUCLIDEAN * THESIS_M["yolo"]
    pooled_interval = learning_curve_interval(s, chosen, sorted(curve_runs), points, pooled)
    curve["pooled"] = {
        "target_m": pooled,
        "size_at_target": fit_learning_curve(points, pooled)["size_at_target"],
        "interval": (pooled_interval or {}).get("size_at_target"),
    }

    def splits(data):
        return {name: split_size(data, name) for name in ("train", "val", "test")}

    # SGBM + ICP's file as the evaluation read it (named by the set where it is not native).
    sgbm_source = (model_entry(pair_report, "sgbm-icp") or {}).get("source")
    sgbm_file = Path(sgbm_source or s.out / "predictions" / "classical-pairs.parquet")

    return {
        "scale": s.scale_name,
        "seed": s.seed,
        "machine": cpu_model(),
        "precision": runs[1.0]["precision"],
        "rig_hfov_deg": rig_hfov_deg(Dataset(pairs).card()),
        "pairs": {
            "dataset": pairs.name,
            "splits": splits(pairs),
            "chosen_recipe": chosen,
            "yolo": recipes[chosen],
            "yolo_by_recipe": recipes,
            "sgbm_icp": model_row(pair_report, "sgbm-icp"),
            "sgbm_icp_unflagged": confident_only(sgbm_file),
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


def reproduce_command(scale: str) -> str:
    return "make reproduce" + (f" SCALE={scale}" if scale != "medium" else "")


def keypoint_part_records(result: dict, command: str) -> list[dict]:
    """The records of the key points' rows (``result["keypoints"]`` and, where scored,
    ``result["keypoints_finish"]``), each naming the rig's field of view."""
    records = keypoint_records(result["keypoints"], command + " KEYPOINTS=1")
    if (result.get("keypoints_finish") or {}).get("sequences"):
        # The tracker's figures are the finish's, the estimator as it runs live.
        records = [r for r in records if not r["name"].startswith("tracker_")]
    if result.get("keypoints_finish"):
        size = "x".join(map(str, result["keypoints_finish"]["finish_size"]))
        records += keypoint_records(result["keypoints_finish"], command + " KEYPOINTS=1",
                                    prefix=f"reproduce_finish{size}")  # fmt: skip
    hfov = result["keypoints"].get("rig_hfov_deg")
    return [{**r, "rig_hfov_deg": hfov} for r in records]


def benchmark_records(result: dict) -> list[dict]:
    from stereo_lightning.machine.benchrecord import record

    command = reproduce_command(result["scale"])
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
        # The per-coordinate readings of the thesis's "RMSE" (docs/thesis.md §6), beside.
        *[
            (f"reproduce_{model}_test_{reading}_m", row.get(f"{reading}_m"), "m")
            for model, row in (
                ("yolo", result["pairs"]["yolo"]),
                ("sgbm_icp", result["pairs"]["sgbm_icp"]),
                ("cnn_lstm", result["sequences"]["cnn_lstm"]),
                ("cnn_last_frame", result["sequences"]["cnn_last_frame"]),
            )
            for reading in ("rmse_pooled", "rmse_axis_mean")
        ],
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
        *curve3_size_values(result["learning_curve"]),
        *[
            (f"reproduce_yolo_{recipe}_recipe_test_rmse_m", row["rmse_m"], "m")
            for recipe, row in result["pairs"].get("yolo_by_recipe", {}).items()
        ],
    ]
    values += pose_values(result.get("pose"))
    records = [
        record(name, value, unit, command, precision=precision)
        for name, value, unit in values
        if value is not None
    ]
    # Which camera every figure was measured through: the 90° first guess and the fitted 70°
    # rig give figures of the same names.
    records = [{**r, "rig_hfov_deg": result.get("rig_hfov_deg")} for r in records]
    if result.get("keypoints"):
        records += keypoint_part_records(result, command)
    return records


def pose_values(pose: dict | None) -> list[tuple[str, float | None, str]]:
    """The 6-DoF row's figures (``pose_summary``), where make reproduce POSE=1 fitted it."""
    if not pose:
        return []
    values = [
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
    return values


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = job_parser("stereo_lightning.pipelines.reproduce", __doc__)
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
        bench_out=args.bench_out,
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

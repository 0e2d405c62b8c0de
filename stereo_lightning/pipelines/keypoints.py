"""The estimator beyond the thesis, measured on the reproduction's test pairs.

    python -m stereo_lightning.pipelines.keypoints [--train-fraction 0.25] [--bench-out F]

Fits the stereo key-point model (docs/keypoints.md) on a fraction of the fitted-rig medium
set's train split, predicts its test split, runs SGBM + ICP on its own and started from the
key-point estimates (the hybrid: ``classical --start-from``), and scores all three with
``evaluate``: RMSE, median, p95 and attitude with 90 % bootstrap intervals, and which path
decided the hybrid's pairs. Every step is kept under runs/keypoints and reports/keypoints, so
a rerun (or the next session) continues where a kill stopped it. Each training fraction
has its own folder, reports/keypoints/train<fraction>/. ``make reproduce KEYPOINTS=1`` runs
the same (``run``) on the whole train split beside the thesis's rows, and on the last frame
of each test sequence.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.classical.bias import (
    MIN_VALIDATION_PAIRS,
    family_of_rows,
    validation_icp_rows,
)
from stereo_lightning.classical.hybrid import HOLD_SIGMAS, PATHS, trust_bound
from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.card import receiver_families
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.evaluation.predictions import error_distances, flag_columns
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.gap import cm_interval
from stereo_lightning.pipelines.gap import summary as interval_summary
from stereo_lightning.pipelines.reproduce import (
    SCALES,
    Settings,
    classical,
    evaluate,
    fit,
    predict,
    render,
    run_summary,
    step,
)
from stereo_lightning.pipelines.steps import PY, REPO, classical_command

PROGRAM = "keypoints"
KEYPOINT_LABEL = "Stereo key points"
HYBRID_LABEL = "SGBM + ICP, key-point start"  # the hybrid (classical.hybrid) from them
CNN_HYBRID_LABEL = "SGBM + ICP, CNN start"
# The hybrid with ICP's systematic error, fitted on its validation rows, taken off (classical.bias).
DEBIASED_LABEL = "SGBM + ICP, key-point start, bias off"
# The same estimators on the last frame of each test sequence (make reproduce KEYPOINTS=1).
LAST_FRAME = ", last frame"
# make gap's CNN on the same pairs (mirroring, 813 training pairs): a second learned start.
GAP_CNN_PREDICTIONS = (
    REPO / "reports" / "gap" / "predictions" / "fitted-rig-mirror-train0.2500.parquet"
)


FAMILIES = "-families"  # the medium set's plan with three receiver families (--families)
# --range: the pair set's plan rules; 12-50 is the thesis's whole approach at the medium size.
RANGES = {"12-20": "cnn-12-20-bg-rot-boom-medium", "12-50": "cnn-12-50-medium"}
DEFAULT_RANGE = "12-20"
# --input 640x360: the same poses rendered at 640x360 (make gap's downscaled-render set), seen
# by the network at that size, f twice the native set's.
INPUT_SIZES = {"320x180": (320, 180), "640x360": (640, 360)}
DEFAULT_INPUT = "320x180"
INPUT_RENDERS = {"320x180": "", "640x360": "-640"}  # the pair set's config suffix per input
# --finish 640x360: SGBM + ICP, the SGBM + ICP the hybrid finishes with and the scores on the
# same poses rendered at that size, the network trained and run at its own input as ever (the
# two renders share sample ids, so its estimates start ICP on the other).
# --train-alternate cycles: half the training images from a Cycles render of the same poses.
ALTERNATES = {"cycles": "-cycles-train"}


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


def range_of(pairs_config: str) -> str:
    """The RANGES key whose plan a pair config (or a variant of it) follows."""
    return max((k for k, base in RANGES.items() if pairs_config.startswith(base)),
               key=lambda k: len(RANGES[k]))  # fmt: skip


def alternate_render(s: Settings, kind: str, fraction: float) -> Path:
    """The training pairs of ``fraction`` rendered the ``kind`` way (ALTERNATES), from its
    config (configs/render/<pairs config><suffix><fraction>.yaml), rendered on first use."""
    from stereo_lightning.errors import InputError

    config = f"{s.scale.pairs_config}{ALTERNATES[kind]}{fraction:g}"
    if not (REPO / "configs" / "render" / f"{config}.yaml").is_file():
        raise InputError(
            f"--train-alternate {kind} at --train-fraction {fraction:g}: no render config "
            f"configs/render/{config}.yaml (copy the 0.25 one and set render.only_fraction)"
        )
    return render(s, config, None)


def hybrid(
    s: Settings, data: Path, start_from: Path, name: str, last_frames=False, split="test",
    trust_from: Path | None = None,
) -> Path:  # fmt: skip
    """SGBM + ICP started from a learned file; ``split="val,test"`` where that file holds the
    validation split too, so that ``evaluate`` can calibrate the hybrid's σ there.
    ``trust_from``: a learned file with clean validation rows (the key points' own) whose σ
    bounds where the start is trusted (``classical.hybrid.trust_bound``)."""
    bound = None if trust_from is None else trust_bound(trust_from)
    suffix = "" if bound is None else f"-trust{bound:.3f}"
    predictions = s.out / "predictions" / f"{name}{suffix}.parquet"
    # Made again when the start is newer (its model predicted again, by a newer geometry).
    if not predictions.exists() or predictions.stat().st_mtime_ns < start_from.stat().st_mtime_ns:
        args = classical_command(data, predictions, overwrite=True, start_from=start_from,
                                 last_frames=last_frames, split=split,
                                 trust_sigma_m=bound)  # fmt: skip
        step(s, f"SGBM + ICP from {start_from.stem}", args, f"hybrid-{name}")
    return predictions


def debias(s: Settings, predictions: Path, data: Path | None = None) -> Path | None:
    """The hybrid's file with ICP's bias, fitted on its validation rows, taken off its ICP rows
    (``python -m stereo_lightning.classical.bias``), one fit per receiver family where
    ``data``, the set it is of, mixes them; None where too few validation pairs were ICP's
    to fit it (a small scale's)."""
    out = predictions.with_name(f"{predictions.stem}-debiased.parquet")
    # Made again when the hybrid's file is newer (a rerun that replaced it).
    if not out.exists() or out.stat().st_mtime_ns < predictions.stat().st_mtime_ns:
        table = pq.read_table(predictions)
        by_family = data is not None and len(receiver_families(Dataset(data).card())) > 1
        groups = family_of_rows(table, data) if by_family else np.zeros(table.num_rows)
        fewest = min(validation_icp_rows(table.filter(groups == g)) for g in set(groups))
        if fewest < MIN_VALIDATION_PAIRS:
            where = "of a family in" if by_family else "in"
            print(f"[{PROGRAM}] ICP's bias: fewer than {MIN_VALIDATION_PAIRS} validation pairs "
                  f"{where} {predictions.name}, left on")  # fmt: skip
            return None
        args = [PY, "-m", "stereo_lightning.classical.bias", "--predictions", str(predictions),
                "--out", str(out), "--bias-out", str(out.with_suffix(".bias.json")),
                "--overwrite", *(["--by-family", str(data)] if by_family else [])]  # fmt: skip
        step(s, f"ICP's bias off {predictions.stem}", args, f"debias-{predictions.stem}")
    return out


def run(
    s: Settings,
    fraction: float,
    cnn_predictions: Path | None = None,
    sequences: Path | None = None,
    sgbm: tuple[Path | None, Path | None] = (None, None),
    train_degradations: Path | None = None,
    input_size: str = DEFAULT_INPUT,
    train_alternate: str | None = None,
    finish: str | None = None,
) -> dict:
    """Fit the key-point model on ``fraction`` of the scale's pair set, and score it, SGBM +
    ICP and the hybrid on its test pairs; with ``sequences``, on the last frame of each test
    sequence too. ``sgbm``: SGBM + ICP's prediction files (pairs, last frames) where a caller
    has them already (make reproduce); else they are made here. ``train_degradations``: a
    degradation config drawn per training pair (domain randomisation; the DataModule's).
    ``input_size``: the network's (W x H) of INPUT_SIZES, on a set rendered at that size.
    ``train_alternate``: a key of ALTERNATES, the other render each training pair's image is
    drawn from half the time (the training pairs alone, rendered by ``alternate_render``).
    ``finish``: a key of INPUT_SIZES, the render SGBM + ICP and the scores use instead."""
    pairs = render(s, s.scale.pairs_config, s.scale.pairs_count)
    name = f"keypoint-train{fraction:.4f}"
    width, height = INPUT_SIZES[input_size]
    extra = ["--data.init_args.train_fraction", repr(fraction)]
    extra += ["--model.init_args.input_size", f"[{width}, {height}]"]
    if train_degradations is not None:
        extra += ["--data.init_args.train_degradations", str(train_degradations)]
    if train_alternate is not None:
        other = alternate_render(s, train_alternate, fraction)
        extra += ["--data.init_args.train_alternate", str(other)]
    run_dir = fit(s, name, s.scale.keypoint_recipe, pairs, s.scale.keypoint_max_epochs,
                  extra)  # fmt: skip
    # The validation split too: evaluate fits σ's temperature there (and scores the test).
    keypoints = predict(s, name, run_dir, ["--data.init_args.predict_split", "val,test"])
    scored_on = pairs
    if finish is not None:
        base = s.scale.pairs_config.removesuffix(INPUT_RENDERS[input_size])
        scored_on = render(s, base + INPUT_RENDERS[finish], s.scale.pairs_count)
    classical_pairs = sgbm[0] or classical(s, scored_on, f"classical-{scored_on.name}")
    mixed = hybrid(s, scored_on, keypoints, f"hybrid-{name}", split="val,test",
                   trust_from=keypoints)  # fmt: skip
    debiased = debias(s, mixed, scored_on)
    entries = [
        (KEYPOINT_LABEL, keypoints),
        (HYBRID_LABEL, mixed),
        *([(DEBIASED_LABEL, debiased)] if debiased is not None else []),
        (CLASSICAL_LABEL, classical_pairs),
    ]
    paths = {HYBRID_LABEL: path_counts(mixed)}
    if cnn_predictions is not None and cnn_predictions.is_file():
        # Any learned file can start it: the thesis CNN's too (same test split).
        from_cnn = hybrid(s, scored_on, cnn_predictions, f"hybrid-{cnn_predictions.stem}")
        entries.insert(2, (CNN_HYBRID_LABEL, from_cnn))
        paths[CNN_HYBRID_LABEL] = path_counts(from_cnn)
    result = {
        "fraction": fraction,
        "train_degradations": None if train_degradations is None else str(train_degradations),
        "input_size": [width, height],
        "train_alternate": train_alternate,
        "finish_size": None if finish is None else list(INPUT_SIZES[finish]),
        "data": pairs.name,
        "range": range_of(s.scale.pairs_config),
        "data_root": str(pairs),
        "scored_on": scored_on.name,
        "fit": run_summary(run_dir),
        **scored(s, scored_on, entries),
        "hybrid_paths": paths,
    }
    if debiased is not None:
        result["bias_off_ratio"] = paired_ratios(debiased, mixed)
    by_family = per_family(scored_on, entries)
    if by_family:
        result["per_family"] = by_family
    if sequences is not None:
        result["sequences"] = last_frames(s, name, run_dir, sequences, sgbm[1])
    return result


def last_frames(s: Settings, name: str, run_dir: Path, sequences: Path, sgbm: Path | None) -> dict:
    """The key points, the hybrid and SGBM + ICP on the last frame of each sequence: the
    frame the thesis's CNN-LSTM is scored on, each frame on its own (no memory)."""
    from stereo_lightning.pipelines.reproduce import last_frame_args

    on_last_frames = last_frame_args(sequences, "val,test")
    keypoints = predict(s, f"{name}-last-frame", run_dir, on_last_frames)
    classical_last = sgbm or classical(s, sequences, "classical-sequences", last_frames=True)
    mixed = hybrid(s, sequences, keypoints, f"hybrid-{name}-last-frame", last_frames=True,
                   split="val,test", trust_from=keypoints)  # fmt: skip
    entries = [(KEYPOINT_LABEL + LAST_FRAME, keypoints), (HYBRID_LABEL + LAST_FRAME, mixed),
               (CLASSICAL_LABEL + LAST_FRAME, classical_last)]  # fmt: skip
    return {
        "data": sequences.name,
        **scored(s, sequences, entries),
        "hybrid_paths": {HYBRID_LABEL + LAST_FRAME: path_counts(mixed)},
    }


def per_family(data: Path, entries: list[tuple[str, Path]]) -> dict | None:
    """Each model's test RMSE and median per receiver family, where the set mixes them (the
    grouping and the scores are make robustness's)."""
    from stereo_lightning.dataset import Dataset
    from stereo_lightning.pipelines.robustness import samples_by_family, scores

    test = Dataset(data).manifest(["sample_id"], split="test")["sample_id"].to_pylist()
    groups = samples_by_family(data, set(test))
    if len(groups) < 2:
        return None
    keys = ("count", "rmse_m", "median_m")
    return {
        label: {name: {k: v for k, v in scores(path, "test", ids).items() if k in keys}
                for name, ids in groups.items()}
        for label, path in entries
    }  # fmt: skip


def scored(s: Settings, data: Path, entries: list[tuple[str, Path]]) -> dict:
    """``evaluate``'s rows of ``entries`` with their intervals. σ's temperature is fitted to
    68.3 % coverage on the validation split: the key points' errors are heavy-tailed, and the
    NLL temperature is set by the few gross ones (docs/keypoints.md)."""
    report = evaluate(s, data, entries, ["--calibration-method", "coverage"])
    rows = {entry["label"]: entry for entry in report["models"]}
    return {"models": {label: summary(rows[label], path) for label, path in entries}}


def summary(entry: dict, predictions: Path) -> dict:
    """make gap's row (figures and intervals), with the errors beyond 2 m and the attitude;
    where the file flags its own estimates (``low_confidence``), how many, how many errors
    beyond 2 m it left unflagged, and the RMSE and median of the pairs it trusts."""
    found = interval_summary(entry, predictions)
    errors = error_distances(predictions, "test")
    found["beyond_2m"] = int(np.sum(errors > 2.0))
    found["rotation_rmse_deg"] = (entry.get("attitude") or {}).get("rotation_rmse_deg")
    if "low_confidence" in pq.read_schema(predictions).names:
        flagged = flag_columns(predictions, ("low_confidence",), "test")["low_confidence"].astype(
            bool
        )
        kept = errors[~flagged]
        found["self_flags"] = {
            "flagged": int(flagged.sum()),
            "beyond_2m_unflagged": int(np.sum(kept > 2.0)),
            "kept_rmse_m": float(np.sqrt(np.mean(kept**2))) if len(kept) else None,
            "kept_median_m": float(np.median(kept)) if len(kept) else None,
        }
    return found


def paired_ratios(after: Path, before: Path) -> dict[str, list[float]]:
    """RMSE and median of ``after`` over ``before`` on the same test pairs, each with its
    paired 90 % bootstrap interval: [ratio, low, high]."""
    from stereo_lightning.evaluation.bootstrap import STATISTICS, ratio_interval

    a, b = error_distances(after, "test"), error_distances(before, "test")
    ratios = {}
    for stat in ("rmse", "median"):
        value = STATISTICS[stat](a) / STATISTICS[stat](b)
        ratios[stat] = [value, *ratio_interval(a, b, stat, paired=True)]
    return ratios


def path_counts(predictions: Path) -> dict[str, int]:
    """How many test pairs each path decided (a file may hold the validation split too)."""
    paths = flag_columns(predictions, ("path",), "test")["path"].tolist()
    return {path: paths.count(path) for path in PATHS}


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
        f"{finish_note(result)}. Written by "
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


def input_note(result: dict) -> str:
    width, height = result.get("input_size", INPUT_SIZES[DEFAULT_INPUT])
    return f"{width} × {height}"


def training_images_note(result: dict) -> str:
    config, other = result.get("train_degradations"), result.get("train_alternate")
    note = "" if config is None else f", each training pair degraded per sample by `{config}`"
    if other:
        note += f", each training pair's image drawn half the time from a {other} render"
    return note


def format_tables(result: dict) -> list[str]:
    """The scored rows (and, where ``run`` scored them, the sequences' last frames) as
    Markdown: the metrics table, where each estimator trusts itself, and which path decided
    each hybrid's pairs. Shared with make reproduce's report."""
    lines = ["RMSE and median with their 90 % bootstrap interval over the test pairs.", ""]
    lines += _model_tables(result)
    if result.get("bias_off_ratio"):
        rmse, median = (result["bias_off_ratio"][k] for k in ("rmse", "median"))
        lines += ["", f"ICP's bias off (fitted on the validation split, `classical.bias`), "
                  f"against the hybrid on the same test pairs: RMSE × {rmse[0]:.2f} "
                  f"[{rmse[1]:.2f}, {rmse[2]:.2f}], median × {median[0]:.2f} "
                  f"[{median[1]:.2f}, {median[2]:.2f}] (paired 90 % bootstrap)."]  # fmt: skip
    if result.get("per_family"):
        names = sorted({n for rows in result["per_family"].values() for n in rows})
        header = "| model | " + " | ".join(names) + " |"
        lines += ["", "Per receiver family (test pairs; RMSE / median cm):", "", header,
                  "|---|" + "---|" * len(names)]  # fmt: skip
        for label, rows in result["per_family"].items():
            cells = [f"{100 * rows[n]['rmse_m']:.1f} / {100 * rows[n]['median_m']:.1f} "
                     f"(n {rows[n]['count']})" if n in rows else "—" for n in names]  # fmt: skip
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if result.get("sequences"):
        lines += ["", f"On the last frame of each test sequence of `{result['sequences']['data']}` "
                  "(each frame on its own):", ""]  # fmt: skip
        lines += _model_tables(result["sequences"])
    return lines


def _model_tables(result: dict) -> list[str]:
    lines = [
        "| model | n | RMSE cm | median cm | p95 cm | x / y / z RMSE cm | > 2 m | attitude RMSE |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, row in result["models"].items():
        axes = " / ".join(f"{100 * row[f'rmse_{a}_m']:.1f}" for a in "xyz")
        rotation = row["rotation_rmse_deg"]
        lines.append(
            f"| {label} | {row['count']} | {cm_interval(row, 'rmse')} | "
            f"{cm_interval(row, 'median')} | "
            f"{100 * row['p95_m']:.1f} | {axes} | {row['beyond_2m']} | "
            f"{'—' if rotation is None else f'{rotation:.2f}°'} |"
        )
    flagged = {label: row["self_flags"] for label, row in result["models"].items()
               if row.get("self_flags")}  # fmt: skip
    if flagged:
        lines += ["", "Where each estimator trusts itself: the pairs it flags `low_confidence` "
                  "(SGBM + ICP: too few sensed points or a fit turned beyond the rotation "
                  "noise; the key points: no fit, or one turned beyond it), and the rest. "
                  "Flagged pairs count in every figure above.", "",
                  "| model | flagged | > 2 m not flagged | RMSE of the rest cm | "
                  "median of the rest cm |", "|---|---|---|---|---|"]  # fmt: skip
        for label, f in flagged.items():
            rest = [("—" if f[k] is None else f"{100 * f[k]:.1f}")
                    for k in ("kept_rmse_m", "kept_median_m")]  # fmt: skip
            lines.append(f"| {label} | {f['flagged']} | {f['beyond_2m_unflagged']} | "
                         f"{rest[0]} | {rest[1]} |")  # fmt: skip
    lines += ["", "Which path decided each hybrid's pairs (`learned`: ICP failed or flagged "
              "itself, and the learned estimate answered; `classical-from-learned`: ICP from "
              "the learned start, alone where the key points vouched for it within their trust "
              "bound, the 95th percentile of ‖σ‖ on their clean validation pairs; "
              "`learned-over-icp`: the key points vouched for their estimate and ICP's fit "
              f"lay beyond {HOLD_SIGMAS:g} of their σ from it):", ""]  # fmt: skip
    for label, counts in result["hybrid_paths"].items():
        lines.append(f"- {label}: " + ", ".join(f"{p} {n}" for p, n in counts.items()))
    return lines


def benchmark_records(result: dict, command: str | None = None) -> list[dict]:
    """The key-point model's and the hybrid's test figures: named as the reproduction's when
    trained on the whole train split, by their training fraction otherwise."""
    from stereo_lightning.machine.benchrecord import record

    fraction = result["fraction"]
    tags, options = [], []  # what sets the fit apart from make keypoints's own, and its option
    if result["data"].endswith(FAMILIES):
        tags, options = [*tags, "families"], [*options, "--families"]
    range_m = result.get("range", DEFAULT_RANGE)
    if range_m != DEFAULT_RANGE:
        tags, options = [*tags, range_m.replace("-", "_")], [*options, f"--range {range_m}"]
    default_size = list(INPUT_SIZES[DEFAULT_INPUT])
    if result.get("input_size", default_size) != default_size:
        size = "x".join(map(str, result["input_size"]))
        tags, options = [*tags, f"input{size}"], [*options, f"--input {size}"]
    if result.get("finish_size"):
        size = "x".join(map(str, result["finish_size"]))
        tags, options = [*tags, f"finish{size}"], [*options, f"--finish {size}"]
    if result.get("train_alternate"):
        kind = result["train_alternate"]
        tags, options = [*tags, f"with{kind}"], [*options, f"--train-alternate {kind}"]
    if result.get("train_degradations"):
        tags = [*tags, "randomised"]
        options = [*options, f"--train-degradations {result['train_degradations']}"]
    if tags:  # figures of their own
        prefix = "_".join(["keypoints", *tags, f"train{fraction:g}"]).replace(".", "_")
        command = command or (
            f"make keypoints KEYPOINTS_ARGS='{' '.join(options)} --train-fraction {fraction}'"
        )
    else:
        prefix = "reproduce" if fraction == 1 else f"keypoints_train{fraction:g}".replace(".", "_")
        command = command or "make keypoints" + (
            "" if fraction == 0.25 else f" KEYPOINTS_ARGS='--train-fraction {fraction}'"
        )
    precision = result["fit"].get("precision")
    records = []
    estimators = (("keypoint", KEYPOINT_LABEL), ("hybrid", HYBRID_LABEL),
                  ("hybrid_debiased", DEBIASED_LABEL))  # fmt: skip
    for key, label in estimators:
        if label not in result["models"]:  # a report from before the bias step
            continue
        row = result["models"][label]
        for stat in ("rmse", "median"):
            name = f"{prefix}_{key}_test_{stat}"
            records.append(record(f"{name}_m", row[f"{stat}_m"], "m", command, precision))
            for end, value in zip(("low", "high"), row[f"{stat}_interval_m"], strict=True):
                records.append(record(f"{name}_{end}_m", value, "m", command, precision))
    rotation = result["models"][KEYPOINT_LABEL]["rotation_rmse_deg"]
    if rotation is not None:
        records.append(record(f"{prefix}_keypoint_rotation_error_deg", rotation, "deg", command,
                              precision))  # fmt: skip
    return records


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.pipelines.keypoints"),
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("--train-fraction", type=float, default=0.25)
    parser.add_argument("--families", action="store_true",
                        help="train and score on the medium plan with three receiver families "
                        "(reports/keypoints/families/, per-family rows)")  # fmt: skip
    parser.add_argument("--range", choices=sorted(RANGES), default=DEFAULT_RANGE,
                        help="the pair set's range rules: 12-50 trains and scores on the "
                        "thesis's 12-50 m plan at the medium size (reports/keypoints/range12-50/, "
                        "scored per range band)")  # fmt: skip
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
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "keypoints")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "keypoints")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--workers", type=int, default=2, help="render processes")
    parser.add_argument("--bench-out", type=Path, help="merge the figures into this")
    parser.add_argument("--cnn-predictions", type=Path, default=GAP_CNN_PREDICTIONS,
                        help="a CNN's test predictions, a second start for the hybrid (skipped "
                        "when missing)")  # fmt: skip
    args = parser.parse_args(argv)
    if not 0 < args.train_fraction <= 1:
        parser.error(f"--train-fraction must lie in (0, 1], got {args.train_fraction}")
    started = time.perf_counter()
    # One folder per training size: each keeps its own predictions, evaluation and report.
    if args.train_alternate and (args.families or args.input != DEFAULT_INPUT):
        parser.error(f"--train-alternate {args.train_alternate} is rendered for the native "
                     "A-10 set only; drop --families and --input")  # fmt: skip
    if args.range != DEFAULT_RANGE and (args.families or args.train_alternate):
        parser.error(f"--range {args.range} has no three-family or Cycles render; drop "
                     "--families and --train-alternate")  # fmt: skip
    if args.families and args.input != DEFAULT_INPUT:
        parser.error(f"--input {args.input} has no three-family render; drop --families or it")
    if args.finish is not None and args.finish == args.input:
        parser.error(f"--finish {args.finish}: the network's own input size; pick the other")
    if args.train_degradations is not None and not args.train_degradations.is_file():
        parser.error(f"--train-degradations {args.train_degradations}: no such file")
    variant = [*([f"range{args.range}"] if args.range != DEFAULT_RANGE else []),
               *(["families"] if args.families else []),
               *(["randomised"] if args.train_degradations else []),
               *([f"input{args.input}"] if args.input != DEFAULT_INPUT else []),
               *([f"with-{args.train_alternate}"] if args.train_alternate else [])]  # fmt: skip
    # The finish changes what is scored, not what is trained: the fit is the variant's own.
    folder = args.out.joinpath(*variant, *([f"finish{args.finish}"] if args.finish else []))
    out = folder / f"train{args.train_fraction:g}"
    runs = args.runs.joinpath(*variant)
    refuse_destructive_output(out, folder=True)  # the report folder, before any step
    s = settings(out, runs, args.datasets, args.workers, args.families, args.input, args.range)
    # make gap's CNN saw the native A-10 set only: no second start on another set.
    native = (not args.families and args.input == DEFAULT_INPUT and args.finish is None
              and args.range == DEFAULT_RANGE)  # fmt: skip
    cnn = args.cnn_predictions if native else None
    result = run(s, args.train_fraction, cnn, train_degradations=args.train_degradations,
                 input_size=args.input, train_alternate=args.train_alternate,
                 finish=args.finish)  # fmt: skip
    report = write_report(out, result)
    if args.bench_out:
        from stereo_lightning.machine.benchrecord import emit

        emit(benchmark_records(result), args.bench_out)
    minutes = (time.perf_counter() - started) / 60
    print(f"[{PROGRAM}] done in {minutes:.1f} min; report: {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

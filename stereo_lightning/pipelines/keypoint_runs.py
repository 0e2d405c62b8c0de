"""The stereo key-point model's fit and its scoring beside SGBM + ICP and the hybrid
(``run``): what ``make keypoints`` measures at a training fraction, and ``make reproduce
KEYPOINTS=1`` beside the thesis's rows, on the whole train split and the sequences' last
frames. The steps are the ones ``pipelines.keypoints`` and docs/keypoints.md describe.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from stereo_lightning.classical import LABEL as CLASSICAL_LABEL
from stereo_lightning.classical.bias import (
    MIN_VALIDATION_PAIRS,
    family_of_rows,
    validation_icp_rows,
)
from stereo_lightning.classical.hybrid import PATHS, trust_bound
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.card import receiver_families, rig_hfov_deg
from stereo_lightning.errors import InputError
from stereo_lightning.evaluation.predictions import error_distances, flag_columns
from stereo_lightning.pipelines.runs import (
    Settings,
    classical,
    evaluate,
    fit,
    last_frame_args,
    predict,
    render,
    run_summary,
    step,
)
from stereo_lightning.pipelines.scoring import band_scores, rows_by_label, samples_by_family, scores
from stereo_lightning.pipelines.scoring import summary as interval_summary
from stereo_lightning.pipelines.steps import PY, REPO, HybridStart, classical_command

KEYPOINT_LABEL = "Stereo key points"
HYBRID_LABEL = "SGBM + ICP, key-point start"  # the hybrid (classical.hybrid) from them
CNN_HYBRID_LABEL = "SGBM + ICP, CNN start"
# The hybrid with ICP's systematic error, fitted on its validation rows, taken off (classical.bias).
DEBIASED_LABEL = "SGBM + ICP, key-point start, bias off"
# The same estimators on the last frame of each test sequence (make reproduce KEYPOINTS=1).
LAST_FRAME = ", last frame"
TRACKED = ", tracked to the last frame"  # every frame estimated, then tracking.kalman
# Each pair's (or frame's) hybrid, bias off where fitted, and key points averaged per axis,
# the weights fitted on the validation rows (tracking.fusion).
FUSED_LABEL = "SGBM + ICP and key points, averaged per axis"

FAMILIES = "-families"  # the medium set's plan with three receiver families (--families)
# --range: the pair set's plan rules; 12-50 is the thesis's whole approach at the medium size.
RANGES = {"12-20": "cnn-12-20-bg-rot-boom-medium", "12-50": "cnn-12-50-medium"}
DEFAULT_RANGE = "12-20"
# --input 640x360: the same poses rendered at 640x360 (make gap's downscaled-render set), seen
# by the network at that size, f twice the native set's.
INPUT_SIZES = {"320x180": (320, 180), "640x360": (640, 360)}
DEFAULT_INPUT = "320x180"
INPUT_RENDERS = {"320x180": "", "640x360": "-640"}  # the pair set's config suffix per input
# The finish's render: the same poses at that size, its validation and test splits only.
FINISH_RENDERS = {"320x180": "", "640x360": "-640-scored"}
# --finish 640x360: SGBM + ICP, the SGBM + ICP the hybrid finishes with and the scores on the
# same poses rendered at that size, the network trained and run at its own input as ever (the
# two renders share sample ids, so its estimates start ICP on the other).
# --train-alternate cycles: half the training images from a Cycles render of the same poses.
ALTERNATES = {"cycles": "-cycles-train"}


def range_of(pairs_config: str) -> str:
    """The RANGES key whose plan a pair config (or a variant of it) follows."""
    return max((k for k, base in RANGES.items() if pairs_config.startswith(base)),
               key=lambda k: len(RANGES[k]))  # fmt: skip


def alternate_render(s: Settings, kind: str, fraction: float) -> Path:
    """The training pairs of ``fraction`` rendered the ``kind`` way (ALTERNATES), from its
    config (configs/render/<pairs config><suffix><fraction>.yaml), rendered on first use."""
    config = f"{s.scale.pairs_config}{ALTERNATES[kind]}{fraction:g}"
    if not (REPO / "configs" / "render" / f"{config}.yaml").is_file():
        raise InputError(
            f"--train-alternate {kind} at --train-fraction {fraction:g}: no render config "
            f"configs/render/{config}.yaml (copy the 0.25 one and set render.only_fraction)"
        )
    return render(s, config, None)


def hybrid(
    s: Settings, data: Path, start_from: Path, name: str, last_frames=False, split="test",
    trust_from: Path | None = None, sparse_within_sigmas: float | None = None,
) -> Path:  # fmt: skip
    """SGBM + ICP started from a learned file; ``split="val,test"`` where that file holds the
    validation split too, so that ``evaluate`` can calibrate the hybrid's σ there.
    ``trust_from``: a learned file with clean validation rows (the key points' own) whose σ
    bounds where the start is trusted (``classical.hybrid.trust_bound``);
    ``sparse_within_sigmas``: the opt-in rule for thin clouds (``classical
    --sparse-within-sigmas``), its files named for it."""
    bound = None if trust_from is None else trust_bound(trust_from)
    suffix = "" if bound is None else f"-trust{bound:.3f}"
    suffix += "" if sparse_within_sigmas is None else f"-sparse{sparse_within_sigmas:g}"
    predictions = s.out / "predictions" / f"{name}{suffix}.parquet"
    # Made again when the start is newer (its model predicted again, by a newer geometry).
    if not predictions.exists() or predictions.stat().st_mtime_ns < start_from.stat().st_mtime_ns:
        start = HybridStart(start_from, bound, sparse_within_sigmas)
        args = classical_command(data, predictions, overwrite=True, last_frames=last_frames,
                                 split=split, start=start)  # fmt: skip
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
            print(f"[{s.program}] ICP's bias: fewer than {MIN_VALIDATION_PAIRS} validation pairs "
                  f"{where} {predictions.name}, left on")  # fmt: skip
            return None
        args = [PY, "-m", "stereo_lightning.classical.bias", "--predictions", str(predictions),
                "--out", str(out), "--bias-out", str(out.with_suffix(".bias.json")),
                "--overwrite", *(["--by-family", str(data)] if by_family else [])]  # fmt: skip
        step(s, f"ICP's bias off {predictions.stem}", args, f"debias-{predictions.stem}")
    return out


def fit_keypoints(
    s: Settings, fraction: float, train_degradations: Path | None = None,
    input_size: str = DEFAULT_INPUT, train_alternate: str | None = None,
) -> tuple[Path, Path]:  # fmt: skip
    """The key-point model's fit on ``fraction`` of the scale's pair set (``run``'s
    arguments); returns the pair set and the run folder. Done once: a later call finds it."""
    pairs = render(s, s.scale.pairs_config, s.scale.pairs_count)
    width, height = INPUT_SIZES[input_size]
    extra = ["--data.init_args.train_fraction", repr(fraction)]
    extra += ["--model.init_args.input_size", f"[{width}, {height}]"]
    if train_degradations is not None:
        extra += ["--data.init_args.train_degradations", str(train_degradations)]
    if train_alternate is not None:
        other = alternate_render(s, train_alternate, fraction)
        extra += ["--data.init_args.train_alternate", str(other)]
    run_dir = fit(s, f"keypoint-train{fraction:.4f}", s.scale.keypoint_recipe, pairs,
                  s.scale.keypoint_max_epochs, extra)  # fmt: skip
    return pairs, run_dir


@dataclass(frozen=True)
class Training:
    """How the key-point model is fitted beyond its recipe (``run``'s keywords of that name)."""

    train_degradations: Path | None = None
    input_size: str = DEFAULT_INPUT
    train_alternate: str | None = None


def run(
    s: Settings,
    fraction: float,
    cnn_predictions: Path | None = None,
    sequences: Path | None = None,
    sgbm: tuple[Path | None, Path | None] = (None, None),
    finish: str | None = None,
    sparse_within_sigmas: float | None = None,
    **training,
) -> dict:
    """Fit the key-point model on ``fraction`` of the scale's pair set, and score it, SGBM +
    ICP and the hybrid on its test pairs; with ``sequences``, on the last frame of each test
    sequence too. ``sgbm``: SGBM + ICP's prediction files (pairs, last frames) where a caller
    has them already (make reproduce); else they are made here. ``train_degradations``: a
    degradation config drawn per training pair (domain randomisation; the DataModule's).
    ``input_size``: the network's (W x H) of INPUT_SIZES, on a set rendered at that size.
    ``train_alternate``: a key of ALTERNATES, the other render each training pair's image is
    drawn from half the time (the training pairs alone, rendered by ``alternate_render``);
    these three are ``training``, the fields of Training. ``finish``: a key of INPUT_SIZES,
    the render SGBM + ICP and the scores use instead. ``sparse_within_sigmas``: the pairs'
    hybrid with the opt-in thin-cloud rule (``classical --sparse-within-sigmas``)."""
    t = Training(**training)
    pairs, run_dir = fit_keypoints(s, fraction, t.train_degradations, t.input_size,
                                   t.train_alternate)  # fmt: skip
    name = f"keypoint-train{fraction:.4f}"
    width, height = INPUT_SIZES[t.input_size]
    # The validation split too: evaluate fits σ's temperature there (and scores the test).
    keypoints = predict(s, name, run_dir, ["--data.init_args.predict_split", "val,test"])
    scored_on = pairs
    if finish is not None:
        base = s.scale.pairs_config.removesuffix(INPUT_RENDERS[t.input_size])
        scored_on = render(s, base + FINISH_RENDERS[finish], s.scale.pairs_count)
    classical_pairs = sgbm[0] or classical(s, scored_on, f"classical-{scored_on.name}")
    mixed = hybrid(s, scored_on, keypoints, f"hybrid-{name}", split="val,test",
                   trust_from=keypoints, sparse_within_sigmas=sparse_within_sigmas)  # fmt: skip
    debiased = debias(s, mixed, scored_on)
    entries = [
        (KEYPOINT_LABEL, keypoints),
        (HYBRID_LABEL, mixed),
        *([(DEBIASED_LABEL, debiased)] if debiased is not None else []),
        (FUSED_LABEL, fused(s, mixed if debiased is None else debiased, keypoints)),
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
        "train_degradations": None if t.train_degradations is None else str(t.train_degradations),
        "input_size": [width, height],
        "train_alternate": t.train_alternate,
        "finish_size": None if finish is None else list(INPUT_SIZES[finish]),
        "sparse_within_sigmas": sparse_within_sigmas,
        "data": pairs.name,
        "range": range_of(s.scale.pairs_config),
        "rig_hfov_deg": rig_hfov_deg(Dataset(scored_on).card()),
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
        at_640 = finish is not None or t.input_size != DEFAULT_INPUT  # SGBM matched 640 × 360
        result["sequences"] = last_frames(s, name, run_dir, sequences, sgbm[1], finish, at_640)
    # Beside its steps: what scripts/ship_estimator.py reads (make keypoints also writes it,
    # with its report.md; make reproduce keeps its own whole report apart).
    s.out.mkdir(parents=True, exist_ok=True)
    (s.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def last_frames(
    s: Settings, name: str, run_dir: Path, sequences: Path, sgbm: Path | None,
    finish: str | None = None, debias_frames: bool = False,
) -> dict:  # fmt: skip
    """The key points, the hybrid and SGBM + ICP on the last frame of each sequence: the
    frame the thesis's CNN-LSTM is scored on, each frame on its own (no memory); then every
    frame, tracked. ``finish``: SGBM + ICP, and the scores, on the sequences' render at that
    size (FINISH_RENDERS), the network on ``sequences`` as ever. ``debias_frames``: the
    tracked hybrid is also tracked with ICP's bias, fitted on the validation frames, taken
    off. Last, each frame's hybrid and key points averaged per axis (``fused``), tracked."""
    on_last_frames = last_frame_args(sequences, "val,test")
    keypoints = predict(s, f"{name}-last-frame", run_dir, on_last_frames)
    finished, on = sequences, ""
    if finish is not None:
        finished = render(s, sequences.name + FINISH_RENDERS[finish], None)
        on = f"-{finish}"  # its own files: a report folder may hold the 320 × 180 ones too
    if sgbm is None:
        label = "classical-sequences" if finish is None else f"classical-{finished.name}"
        sgbm = classical(s, finished, label, last_frames=True)
    mixed = hybrid(s, finished, keypoints, f"hybrid-{name}-last-frame{on}", last_frames=True,
                   split="val,test", trust_from=keypoints)  # fmt: skip
    # Every frame, each on its own, then tracked over its sequence (tracking.kalman): the
    # estimators with memory, scored on the same last frames.
    every_frame = last_frame_args(sequences, "val,test", every_frame=True)
    keypoints_all = predict(s, f"{name}-every-frame", run_dir, every_frame)
    mixed_all = hybrid(s, finished, keypoints_all, f"hybrid-{name}-every-frame{on}",
                       split="val,test", trust_from=keypoints_all)  # fmt: skip
    entries = [(KEYPOINT_LABEL + LAST_FRAME, keypoints), (HYBRID_LABEL + LAST_FRAME, mixed),
               (KEYPOINT_LABEL + TRACKED, tracked(s, sequences, keypoints_all)),
               (HYBRID_LABEL + TRACKED, tracked(s, finished, mixed_all))]  # fmt: skip
    debiased_all = debias(s, mixed_all, finished) if debias_frames else None
    if debiased_all is not None:
        entries.append((DEBIASED_LABEL + TRACKED, tracked(s, finished, debiased_all)))
    fused_all = fused(s, mixed_all if debiased_all is None else debiased_all, keypoints_all)
    entries.append((FUSED_LABEL + TRACKED, tracked(s, finished, fused_all)))
    entries.append((CLASSICAL_LABEL + LAST_FRAME, sgbm))
    return {
        "data": finished.name,
        **scored(s, finished, entries),
        "hybrid_paths": {HYBRID_LABEL + LAST_FRAME: path_counts(mixed)},
    }


def tracked(s: Settings, sequences: Path, per_frame: Path) -> Path:
    """``per_frame``'s estimates tracked over each sequence, at its last frame (``track``);
    made again when the per-frame file is newer."""
    out = per_frame.with_name(f"{per_frame.stem}-tracked.parquet")
    if not out.exists() or out.stat().st_mtime_ns < per_frame.stat().st_mtime_ns:
        args = [PY, "-m", "stereo_lightning.tracking", "--data", str(sequences),
                "--predictions", str(per_frame), "--out", str(out), "--overwrite"]  # fmt: skip
        step(s, f"track {per_frame.stem}", args, f"track-{per_frame.stem}")
    return out


def fused(s: Settings, hybrid_frames: Path, keypoint_frames: Path) -> Path:
    """Each pair's or frame's hybrid and key-point estimates averaged per axis, the weights
    fitted on the validation rows (``tracking.fusion``: their errors are nearly
    uncorrelated); made again when either file is newer."""
    out = hybrid_frames.with_name(f"{hybrid_frames.stem}-fused.parquet")
    newest = max(p.stat().st_mtime_ns for p in (hybrid_frames, keypoint_frames))
    if not out.exists() or out.stat().st_mtime_ns < newest:
        args = [PY, "-m", "stereo_lightning.tracking.fusion", "--first", str(hybrid_frames),
                "--second", str(keypoint_frames), "--out", str(out), "--fit-split", "val",
                "--overwrite"]  # fmt: skip
        step(s, f"fuse {hybrid_frames.stem}", args, f"fuse-{hybrid_frames.stem}")
    return out


def per_family(data: Path, entries: list[tuple[str, Path]]) -> dict | None:
    """Each model's test RMSE and median per receiver family, where the set mixes them (the
    grouping and the scores are make robustness's)."""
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
    68.3 % coverage on the validation split, one per axis: the key points' errors are
    heavy-tailed, and the NLL temperature is set by the few gross ones; and depth σ and
    lateral σ are off by different factors, which one factor leaves in the 2σ tails
    (docs/keypoints.md)."""
    report = evaluate(s, data, entries, ["--calibration-method", "coverage-per-axis"])
    rows = rows_by_label(report)
    return {"models": {label: summary(rows[label], path) for label, path in entries}}


def summary(entry: dict, predictions: Path) -> dict:
    """make gap's row (figures and intervals), with the errors beyond 2 m and the attitude;
    where the file flags its own estimates (``low_confidence``), how many, how many errors
    beyond 2 m it left unflagged, and the RMSE and median of the pairs it trusts."""
    found = interval_summary(entry, predictions)
    errors = error_distances(predictions, "test")
    found["beyond_2m"] = int(np.sum(errors > 2.0))
    found["bands"] = band_scores(predictions)
    calibration = entry.get("calibration") or {}
    fitted = calibration.get("calibrated") or calibration.get("raw")
    if fitted:  # σ's coverage on the test split, at the temperature fitted on validation
        found["coverage"] = {k: fitted.get(k) for k in ("coverage_1sigma", "coverage_2sigma")}
        found["coverage"]["calibrated"] = "calibrated" in calibration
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

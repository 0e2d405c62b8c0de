"""The key-point scoring's result (``keypoint_runs.run``) as Markdown tables and benchmark
records: shared by ``make keypoints``'s report and ``make reproduce KEYPOINTS=1``'s."""

from __future__ import annotations

from stereo_lightning.classical.hybrid import HOLD_SIGMAS
from stereo_lightning.pipelines.formatting import cm, cm_interval
from stereo_lightning.pipelines.keypoint_runs import (
    DEBIASED_LABEL,
    DEFAULT_INPUT,
    DEFAULT_RANGE,
    FAMILIES,
    FUSED_LABEL,
    HYBRID_LABEL,
    INPUT_SIZES,
    KEYPOINT_LABEL,
    TRACKED,
)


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
            cells = [f"{cm(rows[n]['rmse_m'])} / {cm(rows[n]['median_m'])} "
                     f"(n {rows[n]['count']})" if n in rows else "—" for n in names]  # fmt: skip
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += _band_table(result)
    if result.get("sequences"):
        lines += ["", f"On the last frame of each test sequence of `{result['sequences']['data']}` "
                  "(each frame on its own, or tracked over its frames):", ""]  # fmt: skip
        lines += _model_tables(result["sequences"])
        lines += _coverage_lines(result["sequences"])
    return lines


def _band_table(result: dict) -> list[str]:
    """Per range band of the true depth, where the test pairs span more than one."""
    rows = {label: row.get("bands") or [] for label, row in result["models"].items()}
    if max((len(bands) for bands in rows.values()), default=0) < 2:
        return []
    lines = ["", "By range band (true x; test pairs):", "",
             "| model | band m | n | RMSE cm | median cm | median / range |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for label, bands in rows.items():
        for band in bands:
            lines.append(f"| {label} | {band['band']} | {band['count']} | {cm(band['rmse_m'])} | "
                         f"{cm(band['median_m'])} | "
                         f"{100 * band['median_fraction_of_range']:.2f} % |")  # fmt: skip
    return lines


def _coverage_lines(result: dict) -> list[str]:
    """σ's coverage of each row that has one (at the temperature fitted on validation)."""
    found = [f"{label} {100 * c['coverage_1sigma']:.0f} / {100 * c['coverage_2sigma']:.0f} %"
             for label, row in result["models"].items() if (c := row.get("coverage"))
             and c.get("coverage_1sigma") is not None]  # fmt: skip
    if not found:
        return []
    return ["", "σ's 1σ / 2σ coverage on the test split (temperature fitted on validation): "
            + "; ".join(found) + "."]  # fmt: skip


def _model_tables(result: dict) -> list[str]:
    lines = [
        "| model | n | RMSE cm | median cm | p95 cm | x / y / z RMSE cm | > 2 m | attitude RMSE |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, row in result["models"].items():
        axes = " / ".join(cm(row[f"rmse_{a}_m"]) for a in "xyz")
        rotation = row["rotation_rmse_deg"]
        lines.append(
            f"| {label} | {row['count']} | {cm_interval(row, 'rmse')} | "
            f"{cm_interval(row, 'median')} | "
            f"{cm(row['p95_m'])} | {axes} | {row['beyond_2m']} | "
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
            rest = [cm(f[k]) for k in ("kept_rmse_m", "kept_median_m")]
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


def benchmark_records(
    result: dict, command: str | None = None, prefix: str | None = None
) -> list[dict]:
    """The key-point model's and the hybrid's test figures: named as the reproduction's when
    trained on the whole train split, by their training fraction otherwise (``prefix``, where
    given, names them instead). Each names the rig's field of view it was measured through."""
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
    if result.get("sparse_within_sigmas") is not None:
        k = result["sparse_within_sigmas"]
        tags, options = [*tags, f"sparse{k:g}"], [*options, f"--sparse-within-sigmas {k:g}"]
    if result.get("train_alternate"):
        kind = result["train_alternate"]
        tags, options = [*tags, f"with{kind}"], [*options, f"--train-alternate {kind}"]
    if result.get("train_degradations"):
        tags = [*tags, "randomised"]
        options = [*options, f"--train-degradations {result['train_degradations']}"]
    if result.get("sequences"):  # scored on them too: the same names, the command says so
        options = [*options, "--sequences"]
    if prefix is not None:
        command = command or "make keypoints"
    elif tags:  # figures of their own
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
                  ("hybrid_debiased", DEBIASED_LABEL), ("averaged", FUSED_LABEL))  # fmt: skip
    for key, label in estimators:
        if label not in result["models"]:  # a report from before the bias step
            continue
        records += figure_records(f"{prefix}_{key}_test", result["models"][label], command,
                                  precision)  # fmt: skip
    rotation = result["models"][KEYPOINT_LABEL]["rotation_rmse_deg"]
    if rotation is not None:
        records.append(record(f"{prefix}_keypoint_rotation_error_deg", rotation, "deg", command,
                              precision))  # fmt: skip
    for key, label in estimators:
        records += band_records(result["models"].get(label), f"{prefix}_{key}", command, precision)
    records += approach_records(result, command, precision)
    hfov = result.get("rig_hfov_deg")
    return [{**r, "rig_hfov_deg": hfov} for r in records] if hfov is not None else records


def band_records(row: dict | None, prefix: str, command: str, precision) -> list[dict]:
    """One estimator's test figures per range band (``scoring.band_scores``)."""
    from stereo_lightning.machine.benchrecord import record

    records = []
    for band in (row or {}).get("bands", []):
        name = f"{prefix}_band_{band['band'].replace('-', '_')}"
        for stat in ("rmse", "median"):
            records.append(record(f"{name}_{stat}_m", band[f"{stat}_m"], "m", command, precision))
        fraction = band["median_fraction_of_range"]
        records.append(record(f"{name}_median_fraction_of_range", fraction, "1", command,
                              precision))  # fmt: skip
    return records


def figure_records(stem: str, scored: dict, command: str, precision) -> list[dict]:
    """``<stem>_{rmse,median}_m`` of one scored row, each with its 90 % interval as
    ``<stem>_<stat>_{low,high}_m`` where the row has one."""
    from stereo_lightning.machine.benchrecord import record

    found = []
    for stat in ("rmse", "median"):
        found.append(record(f"{stem}_{stat}_m", scored[f"{stat}_m"], "m", command, precision))
        interval = scored.get(f"{stat}_interval_m")
        for end, value in zip(("low", "high"), interval or (), strict=interval is not None):
            found.append(record(f"{stem}_{stat}_{end}_m", value, "m", command, precision))
    return found


def tracker_records(stem: str, tracked: dict, label: str, command: str, precision,
                    shared: bool = False) -> list[dict]:  # fmt: skip
    """``<stem>_last_frame_{rmse,median}_m`` and ``<stem>_coverage_{1,2}sigma`` of one tracked
    model; ``shared``: the coverage under ``tracker_coverage_{1,2}sigma`` too."""
    from stereo_lightning.machine.benchrecord import record

    found = figure_records(f"{stem}_last_frame", tracked, command, precision)
    for k in (1, 2):
        value = (tracked.get("coverage") or {}).get(f"coverage_{k}sigma")
        if value is not None:
            names = [f"{stem}_coverage_{k}sigma", *([f"tracker_coverage_{k}sigma"] * shared)]
            found += [record(name, value, "1", command, precision) for name in names]
    return [{**r, "estimator": label} for r in found]


def approach_records(result: dict, command: str, precision) -> list[dict]:
    """The whole-approach figures under their own names: at 12–50 m on the whole train split
    ``keypoints_12_50_{hybrid,keypoint}_test_*`` (the hybrid with ICP's bias off where it was
    fitted; the pairs' average is ``keypoints_*_averaged_*``), and for any range scored on
    its sequences
    ``tracker_<range>_last_frame_{rmse,median}_m`` and ``tracker_<range>_coverage_{1,2}sigma``
    (tracked over each sequence, at its last frame, as the estimator answers: each frame's
    hybrid, with ICP's bias off where the finish fitted it, averaged with its key points where
    that was scored; σ's coverage at the temperature fitted on validation), with
    ``tracker_coverage_{1,2}sigma`` naming the range they are of, and the hybrid alone tracked
    as ``tracker_<range>_hybrid_*`` where the average answers."""

    range_m = result.get("range", DEFAULT_RANGE)
    tag = range_m.replace("-", "_")
    # The images SGBM matched: the finish's, else the network's own.
    finish = "x".join(map(str, result.get("finish_size") or result.get("input_size")
                          or INPUT_SIZES[DEFAULT_INPUT]))  # fmt: skip
    network = "x".join(map(str, result.get("input_size") or INPUT_SIZES[DEFAULT_INPUT]))
    extra = {"range_m": range_m, "finish": finish, "input": network,
             "train_fraction": result["fraction"]}  # fmt: skip
    records = []
    models = result["models"]
    if range_m == "12-50" and result["fraction"] == 1:
        hybrid = DEBIASED_LABEL if DEBIASED_LABEL in models else HYBRID_LABEL
        for stem, label in (("hybrid", hybrid), ("keypoint", KEYPOINT_LABEL)):
            found = figure_records(f"keypoints_12_50_{stem}_test", models[label], command,
                                   precision)  # fmt: skip
            records += [{**r, "estimator": label} for r in found]
    sequence_models = (result.get("sequences") or {}).get("models") or {}
    # As the estimator answers: averaged with the key points where that was scored, the
    # hybrid with ICP's bias off where the finish fitted it; the hybrid alone beside it.
    labels = [k for k in (FUSED_LABEL + TRACKED, DEBIASED_LABEL + TRACKED, HYBRID_LABEL + TRACKED)
              if k in sequence_models]  # fmt: skip
    if labels:
        records += tracker_records(f"tracker_{tag}", sequence_models[labels[0]], labels[0],
                                   command, precision, shared=True)  # fmt: skip
    if labels[0:1] == [FUSED_LABEL + TRACKED] and len(labels) > 1:
        records += tracker_records(f"tracker_{tag}_hybrid", sequence_models[labels[1]],
                                   labels[1], command, precision)  # fmt: skip
    return [{**r, **extra} for r in records]

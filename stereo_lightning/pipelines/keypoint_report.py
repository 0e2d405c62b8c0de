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
    HYBRID_LABEL,
    INPUT_SIZES,
    KEYPOINT_LABEL,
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
    if result.get("train_alternate"):
        kind = result["train_alternate"]
        tags, options = [*tags, f"with{kind}"], [*options, f"--train-alternate {kind}"]
    if result.get("train_degradations"):
        tags = [*tags, "randomised"]
        options = [*options, f"--train-degradations {result['train_degradations']}"]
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
    hfov = result.get("rig_hfov_deg")
    return [{**r, "rig_hfov_deg": hfov} for r in records] if hfov is not None else records

"""`make reproduce`'s report as text and a figure, from its result alone.

``reproduce.build_results`` reads the runs, the prediction files and the evaluation reports
into one dictionary (``report.json``); everything here only formats it, rows known by their
short ids (``pipelines.formatting.ROW_LABELS``).
"""

from __future__ import annotations

from pathlib import Path

from stereo_lightning.evaluation.calibration import temperature_text
from stereo_lightning.evaluation.thesis import TRAINING_PAIRS
from stereo_lightning.pipelines.formatting import (
    THESIS_M,
    THESIS_TEXT,
    cm,
    label_of,
    pooled_sentence,
)
from stereo_lightning.pipelines.keypoint_report import format_tables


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
                f"| {label} | {temperature_text(c['temperature'])} | "
                f"{100 * c['coverage_1sigma']:.1f} % | "
                f"{100 * c['coverage_2sigma']:.1f} % | {c['nll']:.3f} |"
            )
        lines.append("\nA calibrated Gaussian σ covers 68.3 % at 1σ and 95.4 % at 2σ.")
    return "\n".join(lines) + "\n"


def _pair_section(result: dict) -> str:
    p = result["pairs"]
    chosen, recipes, sgbm = p["chosen_recipe"], p["yolo_by_recipe"], p["sgbm_icp"]
    confident = p["sgbm_icp_unflagged"]
    rows = [(label_of(f"yolo-{r}"), recipes[r], THESIS_TEXT["yolo"]) for r in recipes]
    rows.append((label_of("sgbm-icp"), sgbm, THESIS_TEXT["classical"]))
    if confident.get("count"):
        label = f"SGBM + ICP, the {confident['count']} pairs it does not flag"
        rows.append((label, confident, "—"))
    runs = result["runs"]["yolo_by_recipe"]
    selection = ", ".join(
        f"{r} {cm(runs[r]['best_val_rmse_m'])} cm at epoch {runs[r]['best_epoch']}" for r in recipes
    )
    flags = (
        f"SGBM + ICP flags {confident['flagged']} of {sgbm['count']} test pairs "
        f"low-confidence ({confident['failed']} with too few sensed points for any fit, "
        "predicted at the range's centre on the optical axis); every flagged pair still counts "
        "in its RMSE, as in the thesis's metric. The last row leaves them out, to show what the "
        "pipeline does where it trusts itself; it is not comparable with the CNN's rows."
    )
    who = verdict(
        p["yolo"]["rmse_m"], sgbm["rmse_m"], f"The YOLO-inspired CNN ({chosen} recipe)",
        "SGBM + ICP",
    )  # fmt: skip
    pose = pose_section(result["pose"]) if result.get("pose") else ""
    return f"""## Single pairs: the CNN against classical stereo

{table(rows)}

{who}
The recipe was chosen on the validation split (best validation RMSE: {selection});
the CNN-LSTM and the learning curve use it. The thesis recipe alone:
{cm(recipes["thesis"]["rmse_m"])} cm against SGBM + ICP's {cm(sgbm["rmse_m"])} cm.

{flags}
{pose}"""


def _sequence_section(result: dict) -> str:
    q = result["sequences"]
    lstm, last = q["cnn_lstm"], q["cnn_last_frame"]
    rows = [
        (label_of("cnn-lstm"), lstm, THESIS_TEXT["cnn_lstm"]),
        (label_of("cnn-last-frame"), last, THESIS_TEXT["cnn_last_frame"]),
        (label_of("sgbm-icp-last-frame"), q["sgbm_icp_last_frame"], THESIS_TEXT["classical"]),
    ]
    who = verdict(
        lstm["rmse_m"], last["rmse_m"], "The Transfer-train CNN-LSTM", "the CNN on the last frame"
    )
    run = result["runs"]["cnn_lstm"]
    return f"""## Sequences: the CNN-LSTM against its own CNN

{table(rows)}

{who}
Best epoch {run["best_epoch"]} (validation RMSE {cm(run["best_val_rmse_m"])} cm).
"CNN on the last frame" is the CNN the CNN-LSTM was initialised from, run on the fourth frame
of each test sequence: what the recurrent head has to beat.
"""


def _curve_text(curve: dict) -> str:
    if curve["exponent"] is None:
        return "Too few points to fit a curve."
    reach = curve["size_at_target"]
    reach_text = f"{reach:,.0f} training pairs" if reach else "never (the curve does not fall)"
    text = (
        f"Fitted exponent **{curve['exponent']:.2f}** (RMSE ∝ n^b over "
        f"{len(curve['points'])} sizes); extrapolated, the thesis's 8.36 cm would need "
        f"{reach_text} (the thesis trained on {TRAINING_PAIRS:,})."
    )
    if curve.get("interval"):
        (low, high), (near, far) = curve["interval"]["exponent"], curve["interval"][
            "size_at_target"]  # fmt: skip
        text += (
            f" 90 % bootstrap interval over the test pairs (resampled together for every "
            f"size): exponent [{low:.2f}, {high:.2f}], size for 8.36 cm "
            f"[{near:,.0f}, {far:,.0f}] pairs."
        )
    pooled = pooled_sentence(curve.get("pooled"), "training pairs", TRAINING_PAIRS)
    return text + (" " + pooled[-1] if pooled else "")


def _curve_section(result: dict) -> str:
    curve = result["learning_curve"]
    lines = "\n".join(
        f"| {row['pairs']:,} | {cm(row['metrics']['rmse_m'])} | "
        + " / ".join(cm(row["metrics"][f"rmse_{a}_m"]) for a in "xyz")
        + f" | {cm(row['metrics']['median_m'])} | {cm(row['run']['best_val_rmse_m'])} "
        f"| {row['run']['best_epoch']} |"
        for row in curve["rows"]
    )
    return f"""## Learning curve

| training pairs | test RMSE cm | x / y / z cm | median cm | best val RMSE cm | best epoch |
|---|---|---|---|---|---|
{lines}

{_curve_text(curve)} ![learning curve](learning_curve.png)
"""


def _keypoints_section(result: dict) -> str:
    """Beyond the thesis (``KEYPOINTS=1``): the stereo key-point model and the hybrid."""
    found = result.get("keypoints")
    if not found:
        return ""
    run = found["fit"]
    tables = "\n".join(format_tables(found))
    return f"""
## Beyond the thesis: stereo key points, and SGBM + ICP started from them

The stereo key-point model (docs/keypoints.md) trained on the same train split (best epoch
{run["best_epoch"]}, validation RMSE {cm(run["best_val_rmse_m"])} cm); the hybrid is SGBM + ICP
started from its estimates (and, a second row, from the chosen CNN's). σ's temperature is
fitted to 68.3 % coverage on the validation split. Per-dataset reports under
[keypoints/](keypoints/).

{tables}
"""


def _splits(sizes: dict) -> str:
    return f"{sizes['train']:,}", f"{sizes['val']:,}", f"{sizes['test']:,}"


def _scaled_down(result: dict) -> str:
    """Where the thesis's models saw 640 × 360 renders scaled down (the ``-640`` sets)."""
    names = (result["pairs"]["dataset"], result["sequences"]["dataset"])
    return ", rendered at 640×360 and scaled down" if all(n.endswith("-640") for n in names) else ""


def format_report(result: dict) -> str:
    """The report's Markdown, from ``build_results``'s dictionary alone."""
    p, q = result["pairs"], result["sequences"]
    pair_train, pair_val, pair_test = _splits(p["splits"])
    seq_train, seq_val, seq_test = _splits(q["splits"])
    seed = "" if result["seed"] is None else f", SEED={result['seed']}"
    machine, precision = result["machine"], result["precision"]
    timings = result["timings_s"]
    step_times = ", ".join(f"{k} {v / 60:.1f} min" for k, v in timings.items()) or "none"
    return f"""# make reproduce — SCALE={result["scale"]}{seed}

Machine: {machine}, training precision `{precision}`. Datasets: `{p["dataset"]}`
({pair_train} train / {pair_val} val /
{pair_test} test pairs) and `{q["dataset"]}`
({seq_train} / {seq_val} /
{seq_test} sequences), the CNNs' input 320×180{_scaled_down(result)}, the thesis's split
fractions. Every number below is on the test split, touched only after model selection on the
validation split. How the variant, the recipe and the scale were chosen: `docs/reproduction.md`.

{_pair_section(result)}
{_sequence_section(result)}
{_curve_section(result)}{_keypoints_section(result)}
Per-dataset reports (range bands, disparity-pixel errors, residual plots):
[{p["dataset"]}]({p["dataset"]}/report.md), [{q["dataset"]}]({q["dataset"]}/report.md).
Step times (summed over every invocation that ran them; {result["total_minutes"]:.0f} min in all):
{step_times}.
"""

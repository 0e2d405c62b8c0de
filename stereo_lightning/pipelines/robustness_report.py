"""The robustness report: ``report.md`` and ``report.json`` from the job's result, one plot per
sweep (RMSE against level) and the contact sheet (one frame at every level). Part of ``make
robustness`` (pipelines.robustness)."""

from __future__ import annotations

import json
from pathlib import Path

from stereo_lightning.dataset import Dataset
from stereo_lightning.pipelines.formatting import cm
from stereo_lightning.pipelines.robustness_steps import Settings, level_samples
from stereo_lightning.pipelines.robustness_sweeps import Sweep


def plot_sweep(sweep: Sweep, results: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    levels = list(range(len(sweep.values) + 1))
    figure, axes = plt.subplots(figsize=(6, 4.2))
    for k, (label, rmse) in enumerate(results.items()):
        colour = f"C{k}"
        axes.plot(levels, rmse, "o-", color=colour, label=label)
        axes.plot([0], [rmse[0]], "s", color=colour, markersize=9, markerfacecolor="none")
        axes.axhline(2 * rmse[0], color=colour, linestyle=":", linewidth=0.8)
    unit = f" ({sweep.unit})" if sweep.unit else ""
    axes.set_xticks(levels, [f"none\n({sweep.none:g})", *[f"{v:g}" for v in sweep.values]])
    axes.set_xlabel(f"{sweep.label}: {sweep.parameter}{unit}")
    axes.set_ylabel("RMSE (m)")
    axes.set_yscale("log")
    axes.set_title("square: clean; dotted: twice the clean RMSE", fontsize=9)
    axes.legend(fontsize=8)
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    save_figure(figure, path)


def contact_sheet(clean: Path, levels: dict[str, list[Path]], path: Path) -> None:
    """One frame (the first sample's left image) clean and at every level of every sweep: a
    row per degradation, a column per level."""
    import cv2
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    sample = min(level_samples(next(iter(levels.values()))[0]))  # in every degraded copy
    table = Dataset(clean).manifest(["sample_id", "left_path"]).to_pydict()
    relative = table["left_path"][table["sample_id"].index(sample)]

    def image(folder: Path):
        # Each copy's image checked against its own frame record as it is read.
        raw = np.frombuffer(Dataset(folder).image_bytes(relative), dtype=np.uint8)
        picture = cv2.imdecode(raw, cv2.IMREAD_COLOR)
        return None if picture is None else picture[..., ::-1]

    columns = 1 + max(len(row) for row in levels.values())
    figure, axes = plt.subplots(
        len(levels), columns, figsize=(1.9 * columns, 1.2 * len(levels)), squeeze=False
    )
    for r, (kind, row) in enumerate(levels.items()):
        for c, folder in enumerate([clean, *row]):
            axis = axes[r][c]
            picture = image(folder)
            if picture is not None:
                axis.imshow(picture)
            axis.set_xticks([])
            axis.set_yticks([])
            if c == 0:
                axis.set_ylabel(kind, fontsize=7)
            if r == 0:
                axis.set_title("clean" if c == 0 else f"level {c}", fontsize=7)
        for c in range(1 + len(row), columns):
            axes[r][c].axis("off")
    figure.tight_layout(pad=0.3)
    save_figure(figure, path)


def write_report(s: Settings, result: dict) -> None:
    s.out.mkdir(parents=True, exist_ok=True)
    (s.out / "report.json").write_text(json.dumps(result, indent=2) + "\n")
    labels = result["models"]
    lines = [
        f"# Robustness of {', '.join(labels)} on {s.data.name} ({s.split})",
        "",
        f"`{result['command']}`. Each degradation is applied alone to the clean {s.split} "
        f"split ({result['samples']} samples), at each level of the sweep; level 0 is the "
        "clean split. RMSE in cm (median / p95 beside it).",
        "",
        "![one frame at every level](contact_sheet.png)",
        "",
        "## Where the RMSE doubles",
        "",
        "| degradation | parameter | " + " | ".join(labels) + " |",
        "|---|---|" + "---|" * len(labels),
    ]
    for kind, sweep in result["sweeps"].items():
        unit = f" ({sweep['unit']})" if sweep["unit"] else ""
        doubles = [sweep["doubles_at"][m] for m in labels]
        cells = ["beyond the sweep" if d is None else f"{d:.3g}" for d in doubles]
        lines.append(f"| {kind} | {sweep['parameter']}{unit} | " + " | ".join(cells) + " |")
    for kind, reason in result["skipped"].items():
        lines.append(f"| {kind} | skipped: {reason} |" + " |" * len(labels))
    for kind, sweep in result["sweeps"].items():
        unit = f" ({sweep['unit']})" if sweep["unit"] else ""
        lines += [
            "",
            f"## {kind}",
            "",
            f"![{kind}]({kind}.png)",
            "",
            f"| level | {sweep['parameter']}{unit} | " + " | ".join(labels) + " |",
            "|---|---|" + "---|" * len(labels),
        ]
        for level, value in enumerate([sweep["none"], *sweep["values"]]):
            cells = []
            for m in labels:
                row = sweep["metrics"][m][level]
                cells.append(f"{cm(row['rmse_m'])} ({cm(row['median_m'])} / {cm(row['p95_m'])})")
            shown = f"none ({value:g})" if level == 0 else f"{value:g}"
            lines.append(f"| {level} | {shown} | " + " | ".join(cells) + " |")
    for section in result.get("rendered", []):
        lines += rendered_lines(section)
    (s.out / "report.md").write_text("\n".join(lines) + "\n")


def rendered_lines(section: dict) -> list[str]:
    told = "largest_rig_error" in section
    what = ", ".join(section["degradations"]) or "none"
    lines = [
        "",
        f"## Re-rendered: {section['name']}",
        "",
        f"The same poses rendered again (`{section['data']}`, {section['engine']}; its "
        f"conditions: {what}; {section['samples']} pairs). RMSE in cm (median / p95).",
    ]
    if told:
        largest = section["largest_rig_error"]
        lines += [
            "",
            f"The right camera drifted per pair by up to {largest['right_yaw_error_deg']:.2g}° "
            f"yaw, {largest['right_pitch_error_deg']:.2g}° pitch, "
            f"{largest['right_roll_error_deg']:.2g}° roll and "
            f"{100 * largest['baseline_scale']:.2g} % baseline. Every model assumes the "
            "nominal rig; SGBM + ICP, the key-point model and each hybrid are also told "
            "each pair's true rig (the thesis's CNNs have no rig to be told).",
        ]
    header = "| model | clean | re-rendered |" + (" told the true rig |" if told else "")
    lines += ["", header, "|---|---|---|" + ("---|" if told else "")]
    keys = ("clean", "rendered", "told_true_rig") if told else ("clean", "rendered")
    for label, row in section["rows"].items():
        shown = [f"{cm(row[k]['rmse_m'])} ({cm(row[k]['median_m'])} / {cm(row[k]['p95_m'])})"
                 if k in row else "—" for k in keys]  # fmt: skip
        lines.append(f"| {label} | " + " | ".join(shown) + " |")
    if "per_family" in section:
        counts = section["family_counts"]
        names = list(counts)
        pairs = ", ".join(f"{n} {c}" for n, c in counts.items())
        lines += ["", f"RMSE in cm per receiver family (pairs: {pairs}):", ""]
        lines += ["| model | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for label, row in section["per_family"].items():
            lines.append(f"| {label} | " + " | ".join(cm(row[n]) for n in names) + " |")
    return lines

"""The key-point model's learning curve, from the sizes ``make keypoints`` has trained.

    python -m stereo_lightning.pipelines.keypoint_curve [--reports reports/keypoints]
        [--bench-out benchmarks.json]

Each ``reports/keypoints/train<fraction>/`` that ``make keypoints KEYPOINTS_ARGS="--train-fraction
F"`` finished is one point: its training-set size, and its key points' and hybrid's errors on
the same test pairs. A power law RMSE ≈ a·n^b is fitted through the points of each estimator,
its exponent with a 90 % bootstrap interval over the test pairs (resampled together for every
size), beside make gap's mirrored thesis CNN on the same rig and test pairs, at every size it
trained. Writes ``curve.md``,
``curve.json`` and ``learning_curve.png`` into the reports folder. Trains nothing.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from stereo_lightning.console import job_parser
from stereo_lightning.errors import InputError, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.pipelines.formatting import THESIS_M, cm
from stereo_lightning.pipelines.keypoint_runs import HYBRID_LABEL, KEYPOINT_LABEL
from stereo_lightning.pipelines.runs import split_size
from stereo_lightning.pipelines.scoring import fit_learning_curve
from stereo_lightning.pipelines.steps import REPO, emit_records

ESTIMATORS = {"keypoint": KEYPOINT_LABEL, "hybrid": HYBRID_LABEL, "cnn": "YOLO CNN (make gap)"}
# make gap's mirrored CNN on the same rig and test pairs: the thesis model's curve beside it.
GAP_PREDICTIONS = REPO / "reports" / "gap" / "predictions"


def curve_points(reports: Path) -> list[dict]:
    """Every finished training size: its fraction, pairs and each estimator's test file."""
    points = []
    for report in sorted(reports.glob("train*/report.json")):
        result = json.loads(report.read_text())
        data = data_root(result)
        pairs = max(1, round(split_size(data, "train") * result["fraction"]))
        files = {key: Path(result["models"][label]["predictions"])
                 for key, label in ESTIMATORS.items() if label in result["models"]}  # fmt: skip
        points.append({"fraction": result["fraction"], "pairs": pairs, "files": files,
                       "best_epoch": result["fit"]["best_epoch"]})  # fmt: skip
    return sorted(points, key=lambda p: p["pairs"])


def data_root(result: dict) -> Path:
    """The pair set a keypoints report scored (reports before ``data_root``: by name)."""
    return Path(result.get("data_root") or REPO / "datasets" / result["data"])


def cnn_points(gap_predictions: Path, data: Path) -> list[dict]:
    """make gap's fitted-rig mirrored CNN at each size it trained (same test pairs)."""
    points = []
    for path in sorted(gap_predictions.glob("fitted-rig-mirror-train*.parquet")):
        fraction = float(path.stem.removeprefix("fitted-rig-mirror-train"))
        pairs = max(1, round(split_size(data, "train") * fraction))
        points.append({"fraction": fraction, "pairs": pairs, "files": {"cnn": path},
                       "best_epoch": None})  # fmt: skip
    return points


def fit_curves(points: list[dict]) -> dict:
    """Per estimator: each size's RMSE and median, the exponent and its interval."""
    import numpy as np

    from stereo_lightning.evaluation.bootstrap import curve_interval
    from stereo_lightning.evaluation.predictions import error_distances

    curves = {}
    for key in ESTIMATORS:
        having = sorted((p for p in points if key in p["files"]), key=lambda p: p["pairs"])
        if not having:
            curves[key] = {"rows": [], "exponent": None}
            continue
        distances = [error_distances(p["files"][key], "test") for p in having]
        rows = [{"pairs": p["pairs"], "fraction": p["fraction"], "best_epoch": p["best_epoch"],
                 "rmse_m": float(np.sqrt(np.mean(d**2))), "median_m": float(np.median(d))}
                for p, d in zip(having, distances, strict=True)]  # fmt: skip
        curve = fit_learning_curve([(r["pairs"], r["rmse_m"]) for r in rows], THESIS_M["yolo"])
        if curve["exponent"] is not None:
            sizes = [r["pairs"] for r in rows]
            found = curve_interval(sizes, distances, THESIS_M["yolo"])
            curve["interval"] = {k: [float(v) for v in found[k]] for k in found}
        curves[key] = {"rows": rows, **curve}
    return curves


def format_curve(curves: dict, cnn_exponent: float | None) -> str:
    lines = ["# The stereo key-point model's learning curve", "",
             "Each training size is one `make keypoints KEYPOINTS_ARGS=\"--train-fraction F\"` run "
             "on the fitted-rig medium set, scored on the same test pairs. Written by "
             "`python -m stereo_lightning.pipelines.keypoint_curve` (`make keypoint-curve`).", "",
             "| estimator | training pairs | RMSE cm | median cm | best epoch |",
             "|---|---|---|---|---|"]  # fmt: skip
    for key, label in ESTIMATORS.items():
        for row in curves[key]["rows"]:
            epoch = "—" if row["best_epoch"] is None else row["best_epoch"]
            lines.append(f"| {label} | {row['pairs']:,} | {cm(row['rmse_m'])} | "
                         f"{cm(row['median_m'])} | {epoch} |")  # fmt: skip
    lines.append("")
    for key, label in ESTIMATORS.items():
        curve = curves[key]
        if curve["exponent"] is None:
            lines.append(f"- {label}: too few sizes for a curve.")
            continue
        low, high = curve.get("interval", {}).get("exponent", (None, None))
        shown = "" if low is None else f" [{low:.2f}, {high:.2f}]"
        sizes = len(curve["rows"])
        lines.append(f"- {label}: RMSE ∝ n^{curve['exponent']:.2f}{shown} over {sizes} "
                     "sizes (90 % bootstrap over the test pairs).")  # fmt: skip
    if cnn_exponent is not None:
        lines.append(f"- The thesis CNN's exponent in `make reproduce`: {cnn_exponent:.2f}.")
    lines.append("")
    lines.append("![learning curves](learning_curve.png)")
    return "\n".join(lines) + "\n"


def plot(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import plain_log_ticks, save_figure

    figure, axes = plt.subplots(figsize=(6, 4))
    for key, label in ESTIMATORS.items():
        rows = curves[key]["rows"]
        axes.plot([r["pairs"] for r in rows], [100 * r["rmse_m"] for r in rows], "o-",
                  label=label)  # fmt: skip
    axes.set(xscale="log", yscale="log", xlabel="training pairs", ylabel="test RMSE (cm)",
             title="Test RMSE against training-set size, fitted 70° rig")  # fmt: skip
    axes.grid(True, which="both", alpha=0.3)
    plain_log_ticks(axes, {r["pairs"] for c in curves.values() for r in c["rows"]})
    axes.legend()
    figure.tight_layout()
    save_figure(figure, path)


def records(curves: dict) -> list[dict]:
    from stereo_lightning.machine.benchrecord import record

    command = "make keypoint-curve"
    found = []
    for key in ESTIMATORS:
        curve = curves[key]
        if curve["exponent"] is None:
            continue
        name = f"keypoints_{key}_learning_curve_exponent"
        found.append(record(name, curve["exponent"], "1", command))
        for end, value in zip(("low", "high"), curve.get("interval", {}).get("exponent", ()),
                              strict=False):  # fmt: skip
            found.append(record(f"{name}_{end}", value, "1", command))
    return found


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = job_parser("stereo_lightning.pipelines.keypoint_curve", __doc__)
    parser.add_argument("--reports", type=Path, default=REPO / "reports" / "keypoints")
    parser.add_argument(
        "--cnn-predictions", type=Path, default=GAP_PREDICTIONS,
        help="make gap's folder of fitted-rig-mirror-train*.parquet",
    )  # fmt: skip
    parser.add_argument("--bench-out", type=Path, help="merge the exponents into this")
    args = parser.parse_args(argv)
    refuse_destructive_output(args.reports, folder=True)  # where the curve is written
    points = curve_points(args.reports)
    sizes = len(points)
    if points:
        first = json.loads(next(args.reports.glob("train*/report.json")).read_text())
        points += cnn_points(args.cnn_predictions, data_root(first))
    if sizes < 2:
        raise InputError(
            f"{args.reports}: {sizes} finished training size(s); a curve needs two "
            '(make keypoints KEYPOINTS_ARGS="--train-fraction F")'
        )
    curves = fit_curves(points)
    reproduce = REPO / "reports" / "reproduce" / "report.json"
    cnn = None
    if reproduce.is_file():
        cnn = json.loads(reproduce.read_text())["learning_curve"]["exponent"]
    (args.reports / "curve.json").write_text(json.dumps(curves, indent=2) + "\n")
    (args.reports / "curve.md").write_text(format_curve(curves, cnn))
    plot(curves, args.reports / "learning_curve.png")
    emit_records(args.bench_out, lambda: records(curves))
    print(f"[keypoint-curve] {args.reports / 'curve.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The SVR's gap to the thesis one factor at a time (make svr-gap).

    .venv/bin/python scripts/svr_gap.py [--out reports/svr-gap] [--bench-out benchmarks.json]

Renders the sphere set (configs/render/sphere.yaml: 63°, a 4 m sphere), the same through the
fitted 70° rig (sphere-hfov70) and with a 2 m sphere (sphere-r2), each 230 positions; fits the
SVR over its full grid on each (the thesis's halving search, 5 folds); and tables each test
split's Euclidean RMSE, its two per-coordinate readings (docs/thesis.md §6), the per-axis RMSEs
and R² beside the thesis's 1.145 m and R² 0.9754; then asks how much one 23-position test split
can say: the sphere set's winner, and the thesis's own winner, refitted over ``--split-draws``
redrawn splits (stereo_lightning.svr.split_draws). Every step is a public command; a rerun
skips what exists (a render continues, a finished fit is kept).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

VARIANTS = (  # (render config, what it changes from the row above it)
    ("sphere", "the sphere set: 63°, 4 m sphere"),
    ("sphere-hfov70", "the fitted rig's 70° field"),
    ("sphere-r2", "a 2 m sphere (63°)"),
)
THESIS = {"rmse_m": 1.145, "r2": 0.9754}
READINGS = (("rmse_m", "Euclidean"), ("rmse_pooled_m", "pooled"),
            ("rmse_axis_mean_m", "axis mean"))  # fmt: skip
# The thesis's winner (docs/thesis.md §7), a candidate of the project's grid.
THESIS_WINNER = {"hog__bins": 5, "hog__cell_size": 8, "hog__cells_per_block": 1,
                 "hog__colour": "gray", "reduce__variance": 0.5, "model__C": 30.0,
                 "model__family": "svr", "model__kernel": "rbf"}  # fmt: skip
QUANTILES = (("p05", 0.05), ("median", 0.5), ("p95", 0.95))
# The bound on the SVR: within this factor of the thesis's figure.
WITHIN = 1.5


def run(args: list[str], log: Path) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as handle:
        done = subprocess.run(args, cwd=REPO, stdout=handle, stderr=subprocess.STDOUT)
    if done.returncode != 0:
        tail = log.read_text().strip().splitlines()[-3:]
        raise SystemExit(f"svr-gap: {' '.join(args[:4])} failed: {' | '.join(tail)} ({log})")


def variant(name: str, out: Path, datasets: Path, runs: Path) -> dict:
    data = datasets / name
    render = [sys.executable, "blender/render_sequences.py", "--config",
              f"configs/render/{name}.yaml", "--out", str(data), "--workers", "2"]  # fmt: skip
    if (data / "dataset.json").exists():
        render.append("--resume")
    print(f"[svr-gap] render {name}", flush=True)
    run(render, out / "logs" / f"render-{name}.log")
    fitted = runs / name
    if not (fitted / "report.json").exists():
        print(f"[svr-gap] SVR full grid on {name}", flush=True)
        run([sys.executable, "-m", "stereo_lightning.svr", "fit", "--data", str(data),
             "--out", str(fitted)], out / "logs" / f"fit-{name}.log")  # fmt: skip
    report = json.loads((fitted / "report.json").read_text())
    return {"name": name, "winner": report["winner"]["name"], **report["metrics"]["test"]}


def markdown(rows: list[dict]) -> str:
    lines = [
        "# The SVR's gap to the thesis, one factor at a time",
        "",
        "Each row changes one thing from the sphere set; 230 positions each (184 train, 23 held "
        "out, 23 test), the full grid's winner retrained on train + held out. Errors in cm on "
        "the test split; the thesis: 114.5 cm, R² 0.9754. Written by `scripts/svr_gap.py` "
        "(`make svr-gap`).",
        "",
        "| set | changes | winner | RMSE | pooled | axis mean | x | y | z | R² "
        "| pooled ÷ thesis | axis mean ÷ thesis |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row, (_, what) in zip(rows, VARIANTS, strict=False):
        cells = [100 * row[key] for key, _ in READINGS]
        axes = [100 * row[f"rmse_{a}_m"] for a in "xyz"]
        ratios = [row[key] / THESIS["rmse_m"] for key in ("rmse_pooled_m", "rmse_axis_mean_m")]
        lines.append(
            f"| `{row['name']}` | {what} | {row['winner']} | "
            + " | ".join(f"{v:.1f}" for v in [*cells, *axes])
            + f" | {row['r2']:.4f} | "
            + " | ".join(f"{r:.2f}×" for r in ratios)
            + " |"
        )
    return "\n".join(lines) + "\n"


def draws_of(name: str, datasets: Path, runs: Path, draws: int) -> list[dict]:
    """The set's own winner and the thesis's, each over ``draws`` redrawn splits of the
    set's own test size."""
    from stereo_lightning.svr.data import load_split
    from stereo_lightning.svr.split_draws import split_draws

    data = datasets / name
    report = json.loads((runs / name / "report.json").read_text())
    size, view = tuple(report["size"]), report["view"]
    splits = [load_split(data, s, size, view) for s in ("train", "holdout", "test")]
    rows = []
    for label, params in (("winner", report["winner"]["params"]), ("thesis_winner", THESIS_WINNER)):
        print(f"[svr-gap] {label} over {draws} redrawn splits of {name}", flush=True)
        found = split_draws(splits, params, len(splits[-1]), draws)
        row = {"label": label, "params": params, "draws": draws, "test_size": found.test_size,
               "within_share_axis_mean": found.share_within("rmse_axis_mean_m",
                                                            WITHIN * THESIS["rmse_m"])}  # fmt: skip
        for key, _ in READINGS:
            row.update({f"{key}_{q}": found.quantile(key, value) for q, value in QUANTILES})
        rows.append(row)
    return rows


def draws_markdown(name: str, rows: list[dict]) -> str:
    from stereo_lightning.svr.search import describe

    first = rows[0]
    lines = [
        "",
        f"## One test split against {first['draws']} redrawn ones (`{name}`)",
        "",
        f"Each draw pools the set's {first['test_size']}-position test split with its other "
        f"rows, draws a new test split of {first['test_size']}, refits the candidate on the "
        "rest and scores it; the hyper-parameters stay fixed. Median [5th, 95th percentile], "
        "cm; the last column is the share of draws whose axis mean is within "
        f"{WITHIN}× of the thesis's 114.5 cm.",
        "",
        "| candidate | RMSE | pooled | axis mean | axis mean ÷ thesis (median) | draws within |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        cells = [
            f"{100 * row[f'{key}_median']:.1f} [{100 * row[f'{key}_p05']:.1f}, "
            f"{100 * row[f'{key}_p95']:.1f}]"
            for key, _ in READINGS
        ]
        ratio = row["rmse_axis_mean_m_median"] / THESIS["rmse_m"]
        which = "the set's winner" if row["label"] == "winner" else "the thesis's winner"
        within = 100 * row["within_share_axis_mean"]
        lines.append(f"| {which}: {describe(row['params'])} | " + " | ".join(cells)
                     + f" | {ratio:.2f}× | {within:.0f} % |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "svr-gap")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "svr-gap")
    parser.add_argument("--bench-out", type=Path)
    parser.add_argument("--split-draws", type=int, default=40,
                        help="redrawn test splits of the sphere set (0: none)")  # fmt: skip
    args = parser.parse_args()
    if args.split_draws < 0:
        parser.error(f"--split-draws must be 0 or more, got {args.split_draws}")
    rows = [variant(name, args.out, args.datasets, args.runs) for name, _ in VARIANTS]
    name = VARIANTS[0][0]
    drawn = draws_of(name, args.datasets, args.runs, args.split_draws) if args.split_draws else []
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps({"sets": rows, "split_draws": drawn},
                                                     indent=2) + "\n")  # fmt: skip
    drawn_md = draws_markdown(name, drawn) if drawn else ""
    (args.out / "report.md").write_text(markdown(rows) + drawn_md)
    if args.bench_out:
        from stereo_lightning.machine.benchrecord import emit, record

        found = [record(f"svr_gap_{row['name'].replace('-', '_')}_test_{key}", row[key], "m",
                        "make svr-gap")
                 for row in rows for key, _ in READINGS]  # fmt: skip
        found += [record(f"svr_gap_{name}_split_draws_{row['label']}_{key}_{q}",
                         row[f"{key}_{q}"], "m", "make svr-gap")
                  for row in drawn for key, _ in READINGS[1:] for q, _ in QUANTILES]  # fmt: skip
        emit(found, args.bench_out)
    print(f"[svr-gap] report: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

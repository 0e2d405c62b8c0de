"""The SVR's gap to the thesis one factor at a time (make svr-gap).

    .venv/bin/python scripts/svr_gap.py [--out reports/svr-gap] [--bench-out benchmarks.json]

Renders the sphere set (configs/render/sphere.yaml: 63°, a 4 m sphere), the same through the
fitted 70° rig (sphere-hfov70) and with a 2 m sphere (sphere-r2), each 230 positions; fits the
SVR over its full grid on each (the thesis's halving search, 5 folds); and tables each test
split's Euclidean RMSE, its two per-coordinate readings (docs/thesis.md §6), the per-axis RMSEs
and R² beside the thesis's 1.145 m and R² 0.9754. Every step is a public command; a rerun skips
what exists (a render continues, a finished fit is kept).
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "reports" / "svr-gap")
    parser.add_argument("--datasets", type=Path, default=REPO / "datasets")
    parser.add_argument("--runs", type=Path, default=REPO / "runs" / "svr-gap")
    parser.add_argument("--bench-out", type=Path)
    args = parser.parse_args()
    rows = [variant(name, args.out, args.datasets, args.runs) for name, _ in VARIANTS]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(rows, indent=2) + "\n")
    (args.out / "report.md").write_text(markdown(rows))
    if args.bench_out:
        from stereo_lightning.machine.benchrecord import emit, record

        emit([record(f"svr_gap_{row['name'].replace('-', '_')}_test_{key}", row[key], "m",
                     "make svr-gap")
              for row in rows for key, _ in READINGS], args.bench_out)  # fmt: skip
    print(f"[svr-gap] report: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

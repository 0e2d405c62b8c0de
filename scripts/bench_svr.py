"""The SVR baseline (thesis chapter II) on the sphere sets: the full default search, timed.

    .venv/bin/python scripts/bench_svr.py [--datasets sphere sphere-small] [--out benchmarks.json]

Each dataset is datasets/<name>, reused when its manifest is complete, else rendered from
configs/render/<name>.yaml first (2 workers; a render killed half-way is resumed). The fit is
the command a user runs, `python -m stereo_lightning.svr fit --data datasets/<name>` with the
default grid (docs/thesis.md §5: 972 candidates, 5-fold halving search, over-fit rule), into a new
run folder under runs/bench/. Records (stereo_lightning.machine.benchrecord), key = the
dataset name with '-' as '_': svr_<key>_test_rmse_m and svr_<key>_test_r2 (the winner
retrained on all non-test data, on the test split; the thesis: 1.145 m and 0.9754 on its
sphere set), svr_<key>_search_s (model selection: every search, the over-fit checks, the
top-5 refits),
svr_<key>_fit_s (the whole command: images, feature bank, search, retrain, report) and
svr_<key>_load_1min (the mean 1-minute load average at the start and end of the fit: the
cores are shared, so a timing means little without it).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.dataset.manifest import ManifestError  # noqa: E402
from stereo_lightning.machine.benchrecord import emit, record  # noqa: E402
from stereo_lightning.svr.data import split_counts  # noqa: E402

PY = sys.executable
DEFAULT_DATASETS = ("sphere", "sphere-small")


def complete(root: Path) -> bool:
    """The manifest lists every sample its config asked for, in the splits the SVR needs."""
    card = root / "dataset.json"
    if not card.is_file():
        return False
    try:
        counts = split_counts(root)
    except ManifestError:
        return False
    wanted = json.loads(card.read_text()).get("config", {}).get("count")
    return wanted is None or sum(counts.values()) >= int(wanted)


def ensure_rendered(name: str) -> Path:
    root = REPO / "datasets" / name
    if complete(root):
        return root
    config = REPO / "configs" / "render" / f"{name}.yaml"
    command = [PY, "blender/render_sequences.py", "--config", str(config), "--out", str(root)]
    command += ["--workers", "2"] + (["--resume"] if (root / "dataset.json").exists() else [])
    print(f"rendering {name}: {' '.join(command)}", flush=True)
    subprocess.run(command, cwd=REPO, check=True)
    if not complete(root):
        raise SystemExit(f"error: {root}: still incomplete after rendering")
    return root


def bench(name: str) -> list[dict]:
    root = ensure_rendered(name)
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S")
    run_dir = REPO / "runs" / "bench" / f"svr-{name}-{stamp}"
    relative = ["-m", "stereo_lightning.svr", "fit", "--data", str(root.relative_to(REPO))]
    relative += ["--out", str(run_dir.relative_to(REPO))]
    load_start = os.getloadavg()[0]
    started = time.perf_counter()
    subprocess.run([PY, *relative], cwd=REPO, check=True)
    wall = time.perf_counter() - started
    load = (load_start + os.getloadavg()[0]) / 2
    report = json.loads((run_dir / "report.json").read_text())
    test = report["metrics"]["test"]
    command = " ".join([".venv/bin/python", *relative])
    key = "svr_" + name.replace("-", "_")
    print(
        f"{name}: {report['winner']['name']}; test RMSE {test['rmse_m']:.3f} m, "
        f"R² {test['r2']:.4f} "
        f"(thesis 1.145 m, 0.9754); search {report['seconds']['search']:.0f} s, "
        f"fit {wall:.0f} s at load {load:.2f}",
        flush=True,
    )
    return [
        record(f"{key}_test_rmse_m", test["rmse_m"], "m", command),
        record(f"{key}_test_r2", test["r2"], "1", command),
        record(f"{key}_search_s", report["seconds"]["search"], "s", command),
        record(f"{key}_fit_s", wall, "s", command),
        record(f"{key}_load_1min", load, "load average", command),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--datasets", nargs="+", default=list(DEFAULT_DATASETS))
    parser.add_argument("--out", type=Path, help="benchmarks.json to merge the records into")
    args = parser.parse_args()
    unknown = [
        n for n in args.datasets if not (REPO / "configs" / "render" / f"{n}.yaml").is_file()
    ]
    if unknown:
        print(f"error: no configs/render/<name>.yaml for {', '.join(unknown)}", file=sys.stderr)
        return 2
    records = []
    for name in args.datasets:
        records += bench(name)
    emit(records, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

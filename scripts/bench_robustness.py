"""How long `make robustness` takes: one CNN and SGBM + ICP on 100 test pairs, every sweep.

    .venv/bin/python scripts/bench_robustness.py
        [--data datasets/cnn-12-20-bg-rot-boom-medium-depth-test]
        [--ckpt runs/reproduce/yolo-mirror/run/checkpoints/best_….ckpt] [--limit 100]
        [--out benchmarks.json]

Runs the robustness command from scratch into a temporary report and work folder (nothing is
reused from an earlier run) and records ``robustness_minutes`` with the number of sweeps and
levels it covered (``robustness_levels``). The default data are the reproduction's test pairs
with the depth pass (configs/render/cnn-12-20-bg-rot-boom-medium-depth-test.yaml, rendered
first if missing, untimed), so that haze is swept too: all seven degradations. Needs `make
reproduce`'s CNN.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.machine.benchrecord import emit, record  # noqa: E402
from stereo_lightning.machine.hardware import default_precision  # noqa: E402
from stereo_lightning.pipelines.robustness import main as robustness_main  # noqa: E402

DEPTH_TEST = "cnn-12-20-bg-rot-boom-medium-depth-test"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=REPO / "datasets" / DEPTH_TEST)
    parser.add_argument("--ckpt", type=Path, help="default: the reproduction's mirrored CNN")
    parser.add_argument("--limit", type=int, default=100)
    parser.add_argument("--out", type=Path, help="benchmarks.json to merge the records into")
    args = parser.parse_args(argv)
    checkpoint = args.ckpt or next(
        iter(sorted((REPO / "runs/reproduce/yolo-mirror/run/checkpoints").glob("best_*.ckpt"))),
        None,
    )
    if checkpoint is None:
        print("error: run `make reproduce` first (its CNN is timed)", file=sys.stderr)
        return 2
    if args.data.name == DEPTH_TEST and not (args.data / "manifest").is_dir():
        render = [sys.executable, str(REPO / "blender" / "render_sequences.py"), "--config",
                  str(REPO / "configs" / "render" / f"{DEPTH_TEST}.yaml"), "--out",
                  str(args.data), "--workers", "2", "--resume"]  # fmt: skip
        subprocess.run(render, check=True, cwd=REPO)
    if not (args.data / "dataset.json").exists():
        print(f"error: --data {args.data}: no dataset card", file=sys.stderr)
        return 2
    command = "python scripts/bench_robustness.py " + " ".join(argv or sys.argv[1:])
    with tempfile.TemporaryDirectory() as tmp:
        report, work = Path(tmp) / "report", Path(tmp) / "work"
        started = time.perf_counter()
        code = robustness_main(
            ["--data", str(args.data), "--ckpts", str(checkpoint), "--limit", str(args.limit),
             "--out", str(report), "--work", str(work)]
        )  # fmt: skip
        minutes = (time.perf_counter() - started) / 60
        if code != 0:
            return code
        result = json.loads((report / "report.json").read_text())
    levels = sum(len(s["values"]) for s in result["sweeps"].values())
    emit(
        [
            record("robustness_minutes", minutes, "min", command, default_precision()),
            record("robustness_levels", levels, "levels", command),
            record("robustness_pairs", result["samples"], "pairs", command),
        ],
        args.out,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

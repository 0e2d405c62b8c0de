"""``make bench``: every benchmark in turn, figures into benchmarks.json, their table into
BENCHMARKS.md and the README's results table.

    .venv/bin/python scripts/bench.py

A step whose inputs another job makes (a trained key-point network, the reproduction's data
or its CNN) is skipped with one line that names that job; the first step that fails ends the
run with its exit status, as make would.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RECORDS = "benchmarks.json"
PAIR_SETS = ("cnn-12-20-bg-rot-small", "cnn-12-20-bg-rot-boom-small")
MEDIUM_SET = Path("datasets/cnn-12-20-bg-rot-boom-medium")
REPRODUCED_CNN = Path("runs/reproduce/yolo-mirror/run/fit.done")
LATENCY = "scripts/bench_latency.py"
# The key-point network the live hybrid starts from, with the validation and test predictions
# its trust bound is scored with: the whole-split one where `make keypoints KEYPOINTS_ARGS=
# "--train-fraction 1"` trained it, else the default run's 813-pair one.
KEYPOINT_RUNS = (
    ("keypoint-train1.0000", "train1"),
    ("keypoint-train0.2500", "train0.25"),
)


def keypoint_network(root: Path = REPO) -> tuple[Path | None, Path | None]:
    """(checkpoint, its predictions or None) of the first key-point run that has a checkpoint;
    (None, None) when none has."""
    for run, report in KEYPOINT_RUNS:
        checkpoints = sorted(
            (root / "runs/keypoints" / run / "run/checkpoints").glob("best_*.ckpt")
        )
        if checkpoints:
            predictions = Path("reports/keypoints", report, "predictions", f"{run}.parquet")
            found = predictions if (root / predictions).is_file() else None
            return checkpoints[0].relative_to(root), found
    return None, None


def python(*args: str) -> list[str]:
    return [sys.executable, *args]


def render(name: str) -> list[str]:
    # Through make: its render target continues a killed render, and the caller's WORKERS and
    # RENDER_ARGS reach it in MAKEFLAGS.
    return [os.environ.get("MAKE", "make"), "render", f"DATASET={name}"]


def hybrid_step(root: Path) -> list[str] | str:
    checkpoint, predictions = keypoint_network(root)
    if checkpoint is None:
        return "the live hybrid: run make keypoints first"
    command = python("scripts/bench_classical.py", "--data", str(MEDIUM_SET), "--pairs", "40")
    command += ["--hybrid", "--keypoint-checkpoint", str(checkpoint)]
    command += ["--trust-from", str(predictions)] if predictions else []
    return [*command, "--out", RECORDS]


# The live estimator's whole path (scripts/profile_hybrid.py) at the 640 × 360 finish: each
# pair of the reproduction's 640 test pairs alone, and the frames of the 640 sequences tracked.
PROFILED_SETS = (
    Path("datasets/cnn-12-20-bg-rot-boom-medium-640-scored"),
    Path("datasets/rnn-12-20-medium-640-scored"),
)
SHIPPED = Path("stereo_lightning/estimator/shipped/keypoints-a10-12-20.npz")


def profile_steps(root: Path) -> list[list[str] | str]:
    if not (root / SHIPPED).is_file():
        return [
            "the live estimator's profile: ship the estimator first (scripts/ship_estimator.py)"
        ]
    found = []
    for data in PROFILED_SETS:
        if (root / data / "dataset.json").is_file():
            found.append(python("scripts/profile_hybrid.py", "--data", str(data), "--pairs", "60",
                                "--out", RECORDS))  # fmt: skip
        else:
            found.append(
                f"the live estimator's profile on {data.name}: make render DATASET={data.name}"
            )
    return found


def steps(root: Path = REPO) -> list[list[str] | str]:
    """The commands in order; a string in place of one says why it is skipped."""
    sets = [str(Path("datasets") / name) for name in PAIR_SETS]
    return [
        python("scripts/bench_render.py", "--out", RECORDS),
        python("scripts/bench_training.py", "--out", RECORDS),
        python(LATENCY, "--out", RECORDS),
        *[render(name) for name in PAIR_SETS],
        python("scripts/bench_classical.py", "--data", *sets, "--pairs", "20", "--out", RECORDS),
        hybrid_step(root),
        *profile_steps(root),
        python("scripts/bench_svr.py", "--out", RECORDS),
        python("scripts/bench_precision_accuracy.py", "--seeds", "0", "1", "--out", RECORDS)
        if (root / MEDIUM_SET / "dataset.json").is_file()
        else "the bf16 accuracy check: run make reproduce first (it renders its data)",
        python("scripts/bench_robustness.py", "--out", RECORDS)
        if (root / REPRODUCED_CNN).is_file()
        else "the robustness timing: run make reproduce first (its CNN is timed)",
        python("scripts/benchmarks_table.py", RECORDS, "BENCHMARKS.md"),
        python("scripts/results_table.py"),
    ]


def environment(command: list[str]) -> dict[str, str]:
    # The latency targets are for an idle machine: OpenMP's default (active) wait, not the
    # script's passive default for shared cores.
    if LATENCY in command:
        return {**os.environ, "OMP_WAIT_POLICY": "ACTIVE"}
    return dict(os.environ)


def main(run: Callable[..., int] = subprocess.call) -> int:
    for step in steps():
        if isinstance(step, str):
            print(f"bench: skipping {step}", flush=True)
            continue
        print(" ".join(step), flush=True)
        code = run(step, cwd=REPO, env=environment(step))
        if code != 0:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())

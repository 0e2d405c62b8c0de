"""Render throughput, anti-aliasing precision and memory of the data studio (blender/scene).

    .venv/bin/python scripts/bench_render.py [--out benchmarks.json] [--only GROUP]
        [--memory-frames N] [--quality-pairs N]

Groups (the default runs throughput and memory, a few minutes on 2 cores; quality is opt-in):

throughput  The real render path: `blender/render_sequences.py --config CONFIG --resolution WxH
            --count N --workers K` in a subprocess, the receiver with boom over the procedural
            ground, for Workbench at 640×360 and 320×180 (K = 1 and 2, and the best of them) and
            Cycles at 16 samples (K = 1: Cycles threads over the cores itself). pairs/s is the
            steady rate, from the output files' times after each worker's first pair (process
            start and scene building excluded), the better of two runs; cpu_s/pair counts
            every process of that run, start-up included: on a shared machine the steadier
            figure. The load average is recorded beside them.
memory      Resident memory over a long in-process run (--memory-frames pairs with depth and
            masks) at 64×36: small so it fits the time (growth is per render, not per pixel).
quality     Why the studio supersamples: a sphere at 12–20 m in the 640×360 rig, its image
            centroid and left–right disparity against the exact centre of its image, for each
            anti-aliasing method, with the CPU seconds per pair of each (in-process).

Records go through stereo_lightning/machine/benchrecord.py: printed as JSON lines and, with --out,
merged into that JSON list (benchmarks.json).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereo_lightning.machine.benchrecord import emit, merge_into, record  # noqa: E402

CONFIG = REPO / "configs" / "render" / "cnn-12-20-bg-rot-boom-small.yaml"
SCENE = "receiver_ground_boom"
# engine, resolution, pairs per run, worker counts tried
THROUGHPUT = [
    ("workbench", (640, 360), 24, (1, 2)),
    ("workbench", (320, 180), 40, (1, 2)),
    ("cycles", (640, 360), 3, (1,)),
    ("cycles", (320, 180), 5, (1,)),
]
# Runs per worker count, alternating (1, 2, 2, 1): other jobs' load comes and goes, so the best
# of two in either order compares the counts more fairly than one run each.
ROUNDS = 2
MEMORY_RESOLUTION = (64, 36)
# name, Workbench render_aa, supersampling factor (the studio's default first)
AA_METHODS = [
    ("ss2", "OFF", 2),
    ("aa8", "8", 1),
    ("aa5", "5", 1),
    ("aa11", "11", 1),
    ("off", "OFF", 1),
]
QUALITY_RIG = {"resolution": (640, 360), "hfov_deg": 90.0, "baseline_m": 2.0, "x_m": (12, 20)}


# ---------------------------------------------------------------------------------------------
# Throughput: the render command line


def steady_pairs_per_s(out: Path, workers: int) -> float:
    """Pairs completed after the K-th (each worker's first carries its start-up) over the time
    they took, from the right images' modification times (a pair's last file written)."""
    times = sorted(p.stat().st_mtime for p in out.glob("images/*/*-right.png"))
    if len(times) <= workers:
        raise RuntimeError(f"only {len(times)} pairs written in {out}")
    return (len(times) - workers) / (times[-1] - times[workers - 1])


def measure_render_cli(engine: str, resolution, count: int, workers: int) -> dict:
    width, height = resolution
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "data"
        command = [
            sys.executable,
            str(REPO / "blender" / "render_sequences.py"),
            "--config", str(CONFIG),
            "--out", str(out),
            "--resolution", f"{width}x{height}",
            "--engine", engine,
            "--count", str(count),
            "--workers", str(workers),
        ]  # fmt: skip
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        result = subprocess.run(command, capture_output=True, text=True, cwd=REPO)
        elapsed = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if result.returncode != 0:
            raise RuntimeError(f"render failed: {result.stderr[-1500:]}")
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return {
            "pairs_per_s": steady_pairs_per_s(out, workers),
            "end_to_end_pairs_per_s": count / elapsed,
            "cpu_s_per_pair": cpu / count,
            "load": os.getloadavg()[0],
        }


def throughput_records(command: str) -> list[dict]:
    records = []
    for engine, (width, height), count, worker_counts in THROUGHPUT:
        name = f"render_{engine}_{width}x{height}_{SCENE}"
        if engine == "cycles":
            name += "_16spp"
        runs = {workers: [] for workers in worker_counts}
        for round_index in range(ROUNDS if len(worker_counts) > 1 else 1):
            order = worker_counts if round_index % 2 == 0 else worker_counts[::-1]
            for workers in order:
                runs[workers].append(measure_render_cli(engine, (width, height), count, workers))
        results = {}
        for workers, found in runs.items():
            found = results[workers] = max(found, key=lambda run: run["pairs_per_s"])
            stem = f"{name}_workers{workers}"
            records += [
                record(f"{stem}_pairs_per_s", found["pairs_per_s"], "pairs/s", command),
                record(f"{stem}_cpu_s_per_pair", found["cpu_s_per_pair"], "cpu_s/pair", command),
                record(f"{stem}_load_average", found["load"], "load (1 min)", command),
            ]
            emit(records[-3:], None)
        best = max(results, key=lambda k: results[k]["pairs_per_s"])
        records += [
            record(f"{name}_pairs_per_s", results[best]["pairs_per_s"], "pairs/s", command),
            record(f"{name}_best_workers", best, "workers", command),
        ]
        emit(records[-2:], None)
    return records


# ---------------------------------------------------------------------------------------------
# In-process measurements (run in a child process: bpy is imported there only)


def studio_config(engine: str, resolution, subject="receiver", camera=None):
    from stereo_lightning.studio.config import config_from_dict

    receiver_scene = subject == "receiver"
    return config_from_dict(
        {
            "name": "bench",
            "camera": {"resolution": list(resolution), **(camera or {})},
            "scene": {
                "subject": subject,
                "boom": receiver_scene,
                "ground": {"enabled": receiver_scene},
            },
            "render": {"engine": engine, "cycles_samples": 16},
        }
    )


def poses(count: int):
    """Deterministic poses spread over the thesis's 12–20 m box."""
    for i in range(count):
        yield (
            (12.0 + (i * 0.37) % 8.0, -3.0 + (i * 0.53) % 6.0, -2.0 + (i * 0.29) % 4.0),
            ((i * 1.3) % 10 - 5, (i * 0.7) % 10 - 5, (i * 2.1) % 10 - 5),
        )


def rss_mib() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def measure_memory(frames: int) -> dict:
    import bpy

    from blender.scene import StudioScene

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        scene = StudioScene(studio_config("workbench", MEMORY_RESOLUTION))
        samples = []
        for index, (position, rotation) in enumerate(poses(frames)):
            scene.render_pair(
                position,
                rotation,
                left=out / "l.png",
                right=out / "r.png",
                left_depth=out / "ld.exr",
                right_depth=out / "rd.exr",
                left_mask=out / "lm.png",
                right_mask=out / "rm.png",
            )
            if index in (49, frames // 2, frames - 1):
                samples.append(rss_mib())
        blocks = sum(len(getattr(bpy.data, k)) for k in ("images", "meshes", "objects"))
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, *samples)
    return {"rss_after_50": samples[0], "rss_mid": samples[1], "rss_end": samples[2],
            "peak": peak, "data_blocks": blocks}  # fmt: skip


def srgb_to_linear(image):
    import numpy as np

    c = np.asarray(image, dtype=float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def sphere_coverage(image):
    """How much of each pixel is sphere: the sky's blue (the corner's) falls to the sphere's
    (≤ 0.06 linear, highlights included) in proportion to coverage. Same estimator for every
    method, so their differences are the anti-aliasing's."""
    import numpy as np

    blue = srgb_to_linear(image)[..., 2]
    sky = blue[0, 0]
    return np.clip((sky - blue) / (sky - 0.06), 0.0, 1.0)


def measure_quality(workbench_aa: str, supersample: int, pairs: int) -> dict:
    import numpy as np
    from PIL import Image

    from blender.scene import StudioScene
    from stereo_lightning.studio.camera import StereoRig

    rig_cfg = QUALITY_RIG
    width, height = rig_cfg["resolution"]
    camera = {"hfov_deg": rig_cfg["hfov_deg"], "baseline_m": rig_cfg["baseline_m"]}
    config = studio_config("workbench", (width, height), "sphere", camera)
    rig = StereoRig(width, height, rig_cfg["hfov_deg"], rig_cfg["baseline_m"])
    scene = StudioScene(config, workbench_aa=workbench_aa, supersample=supersample)
    rng = np.random.default_rng(5)
    errors, disparity_errors, depth_errors = [], [], []
    cpu = 0.0
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        for _ in range(pairs):
            x = rng.uniform(*rig_cfg["x_m"])
            reach = 0.8 * x * np.tan(np.radians(rig_cfg["hfov_deg"]) / 2) - 2.0  # both views
            position = (x, rng.uniform(-reach, reach), rng.uniform(-reach, reach) * height / width)
            start = time.process_time()
            scene.render_pair(position, left=out / "l.png", right=out / "r.png")
            cpu += time.process_time() - start
            found, exact = {}, {}
            for side in ("left", "right"):
                weights = sphere_coverage(np.asarray(Image.open(out / f"{side[0]}.png")))
                rows, cols = np.indices(weights.shape)
                found[side] = (
                    np.array([(weights * (cols + 0.5)).sum(), (weights * (rows + 0.5)).sum()])
                    / weights.sum()
                )
                exact[side] = rig.sphere_image_centre(position, side, 1.0)
                errors.append(found[side] - exact[side])
            error = (found["left"][0] - found["right"][0]) - (exact["left"][0] - exact["right"][0])
            disparity_errors.append(error)
            depth_errors.append(x * x * error / (rig.focal_px * rig_cfg["baseline_m"]))
    errors = np.array(errors)
    bias = errors.mean(axis=0)
    return {
        "centroid_bias_px": float(np.hypot(*bias)),
        "centroid_sd_px": float(np.sqrt(((errors - bias) ** 2).sum(axis=1).mean())),
        "disparity_rms_px": float(np.sqrt(np.mean(np.square(disparity_errors)))),
        "depth_rms_cm": float(100 * np.sqrt(np.mean(np.square(depth_errors)))),
        "cpu_s_per_pair": cpu / pairs,
    }


def child(args) -> int:
    kind, _, spec = args.child.partition(":")
    if kind == "memory":
        result = measure_memory(args.memory_frames)
    else:
        workbench_aa, supersample = spec.split(",")
        result = measure_quality(workbench_aa, int(supersample), args.quality_pairs)
    print("RESULT " + json.dumps(result), flush=True)
    return 0


def run_child(spec: str, args) -> dict:
    command = [sys.executable, __file__, "--child", spec,
               "--memory-frames", str(args.memory_frames),
               "--quality-pairs", str(args.quality_pairs)]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, cwd=REPO)
    lines = [line for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    if result.returncode != 0 or not lines:
        raise RuntimeError(f"bench {spec} failed: {result.stderr[-1500:]}")
    return json.loads(lines[-1][len("RESULT ") :])


def memory_records(args, command: str) -> list[dict]:
    result = run_child("memory", args)
    frames = args.memory_frames
    width, height = MEMORY_RESOLUTION
    records = [
        record(f"render_memory_{width}x{height}_{label}", result[key], "MiB", command)
        for key, label in (
            ("rss_after_50", "rss_after_50_pairs"),
            ("rss_mid", f"rss_after_{frames // 2}_pairs"),
            ("rss_end", f"rss_after_{frames}_pairs"),
            ("peak", f"peak_rss_{frames}_pairs"),
        )
    ]
    emit(records, None)
    return records


def quality_records(args, command: str) -> list[dict]:
    width, height = QUALITY_RIG["resolution"]
    records = []
    for name, workbench_aa, supersample in AA_METHODS:
        result = run_child(f"quality:{workbench_aa},{supersample}", args)
        stem = f"render_aa_{name}_{width}x{height}_sphere"
        batch = [
            record(f"{stem}_{key}", result[key], unit, command)
            for key, unit in (
                ("centroid_bias_px", "px"),
                ("centroid_sd_px", "px"),
                ("disparity_rms_px", "px"),
                ("depth_rms_cm", "cm"),
                ("cpu_s_per_pair", "cpu_s/pair"),
            )
        ]
        emit(batch, None)
        records += batch
    return records


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--memory-frames", type=int, default=2000, help="pairs in the RSS run")
    parser.add_argument("--quality-pairs", type=int, default=16, help="pairs per AA method")
    parser.add_argument("--only", choices=["throughput", "memory", "quality"], help="one group")
    parser.add_argument("--out", type=Path, help="merge the records into this JSON list")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(args)
    command = " ".join(
        [Path(sys.executable).name, "scripts/bench_render.py", *(argv or sys.argv[1:])]
    )
    groups = [args.only] if args.only else ["throughput", "memory"]
    records = []
    if "throughput" in groups:
        records += throughput_records(command)
    if "memory" in groups:
        records += memory_records(args, command)
    if "quality" in groups:
        records += quality_records(args, command)
    if args.out:  # printed as measured; merged once, at the end
        merge_into(args.out, records)
    return 0


if __name__ == "__main__":
    sys.exit(main())

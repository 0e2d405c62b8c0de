"""Render throughput and memory of the data studio's scene (blender/scene.StudioScene).

    .venv/bin/python scripts/bench_render.py [--pairs 20] [--memory-frames 2000] [--out F.jsonl]

Load on a shared machine: each throughput record comes with the CPU seconds per pair.
Each measurement runs in a fresh process (the scene is built once per process, as in a real
render): the receiver with boom and procedural ground, Workbench and Cycles (16 samples) at
640×360 and 320×180; then the resident memory over a long run at 64×36. Prints one JSON record
per line, {name, value, unit, command, date}, and appends them to --out when given.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
THROUGHPUT = [  # engine, resolution, Workbench anti-aliasing samples (the scene's default: 8)
    ("workbench", (640, 360), "8"),
    ("workbench", (640, 360), "5"),
    ("workbench", (320, 180), "8"),
    ("cycles", (640, 360), "8"),
    ("cycles", (320, 180), "8"),
]
MEMORY_RESOLUTION = (64, 36)


def studio_config(engine: str, resolution):
    from stereo_lightning.studio.config import config_from_dict

    return config_from_dict(
        {
            "name": "bench",
            "camera": {"resolution": list(resolution)},
            "scene": {"subject": "receiver", "boom": True, "ground": {"enabled": True}},
            "render": {"engine": engine, "cycles_samples": 16},
        }
    )


def poses(count: int):
    """Deterministic poses spread over the thesis's 12–20 m box."""
    for i in range(count):
        yield (
            (12.0 + (i * 0.37) % 8.0, -3.0 + (i * 0.53) % 6.0, -2.0 + (i * 0.29) % 4.0),
            (
                (i * 1.3) % 10 - 5,
                (i * 0.7) % 10 - 5,
                (i * 2.1) % 10 - 5,
            ),
        )


def rss_mib() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def measure_throughput(engine: str, resolution, workbench_aa: str, pairs: int) -> dict:
    from blender.scene import StudioScene

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        scene = StudioScene(studio_config(engine, resolution), workbench_aa=workbench_aa)
        poses_iter = poses(pairs + 1)
        position, rotation = next(poses_iter)  # warm-up: first-render set-up is not per pair
        scene.render_pair(position, rotation, left=out / "l.png", right=out / "r.png")
        start, cpu_start = time.perf_counter(), time.process_time()
        for position, rotation in poses_iter:
            scene.render_pair(position, rotation, left=out / "l.png", right=out / "r.png")
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    # CPU seconds (all of the process's threads) per pair vary less than wall time when other
    # jobs share the cores; on an idle machine pairs/s ≈ cores / cpu_s_per_pair at best.
    return {"pairs_per_s": pairs / elapsed, "cpu_s_per_pair": cpu / pairs,
            "blender": scene.blender_version}  # fmt: skip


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
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"rss_after_50": samples[0], "rss_mid": samples[1], "rss_end": samples[2],
            "peak": peak, "data_blocks": blocks}  # fmt: skip


def record(name, value, unit, command) -> dict:
    return {
        "name": name,
        "value": round(float(value), 4),
        "unit": unit,
        "command": command,
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }


def child(args) -> int:
    sys.path.insert(0, str(REPO))
    if args.child == "memory":
        result = measure_memory(args.memory_frames)
    else:
        engine, size, workbench_aa = args.child.split(":")
        resolution = tuple(map(int, size.split("x")))
        result = measure_throughput(engine, resolution, workbench_aa, args.pairs)
    print("RESULT " + json.dumps(result), flush=True)
    return 0


def run_child(spec: str, args) -> dict:
    command = [sys.executable, __file__, "--child", spec, "--pairs", str(args.pairs),
               "--memory-frames", str(args.memory_frames)]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, cwd=REPO)
    lines = [line for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    if result.returncode != 0 or not lines:
        raise RuntimeError(f"bench {spec} failed: {result.stderr[-1500:]}")
    return json.loads(lines[-1][len("RESULT ") :])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=20, help="timed pairs per measurement")
    parser.add_argument("--memory-frames", type=int, default=2000, help="pairs in the RSS run")
    parser.add_argument("--only", choices=["throughput", "memory"], help="run one group")
    parser.add_argument("--out", type=Path, help="append the JSON records to this file")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(args)
    command = " ".join(
        [Path(sys.executable).name, "scripts/bench_render.py", *(argv or sys.argv[1:])]
    )
    records = []
    if args.only in (None, "throughput"):
        for engine, (width, height), workbench_aa in THROUGHPUT:
            result = run_child(f"{engine}:{width}x{height}:{workbench_aa}", args)
            name = f"render_{engine}_{width}x{height}_receiver_ground_boom"
            if engine == "workbench":
                name += f"_aa{workbench_aa}"
            else:
                name += "_16spp"
            records.append(record(name, result["pairs_per_s"], "pairs/s", command))
            records.append(record(f"{name}_cpu", result["cpu_s_per_pair"], "cpu_s/pair", command))
            print(json.dumps(records[-2]), json.dumps(records[-1]), sep="\n", flush=True)
    if args.only in (None, "memory"):
        result = run_child("memory", args)
        frames = args.memory_frames
        for key, label in (
            ("rss_after_50", "rss_after_50_pairs"),
            ("rss_mid", f"rss_after_{frames // 2}_pairs"),
            ("rss_end", f"rss_after_{frames}_pairs"),
            ("peak", f"peak_rss_{frames}_pairs"),
        ):
            records.append(record(f"render_memory_64x36_{label}", result[key], "MiB", command))
            print(json.dumps(records[-1]), flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a") as handle:
            handle.writelines(json.dumps(r) + "\n" for r in records)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``python -m stereo_lightning.studio.degrade``: a clean dataset → a degraded copy of it.

    python -m stereo_lightning.studio.degrade --data datasets/CLEAN --config D.yaml \\
        --out datasets/DEGRADED [--workers K] [--split test] [--limit N]

The degraded dataset has the same layout, manifest rows and labels as the clean one (so every
reader takes it as it is); its images are the clean ones after the degradations of the config,
in order, and its card records the config, the clean dataset it came from and, per frame, the
parameters drawn. Each parameter is a number, or ``[low, high]`` drawn uniformly per sample;
every draw is seeded from (seed, sample, degradation), so the output's bytes depend on neither
``--workers`` nor the order of work. A degradation config (all keys shown, one of each kind):

    name: my-degraded-set            # default: <clean name>-degraded
    seed: 7                          # default: the clean dataset's seed
    degradations:
      - {kind: sensor_noise, full_well_e: [500, 5000], read_sigma_dn: 2.0}
      - {kind: exposure, gain: [0.3, 1.0], gamma: 1.0}
      - {kind: motion_blur, length_px: [0, 6], angle_deg: [0, 180]}  # or exposure_s: 0.02
      - {kind: haze, beta_per_m: 0.002, airlight: [0.8, 0.82, 0.85]}  # needs render.depth
      - {kind: jpeg, quality: [30, 90]}
      - {kind: lens_distortion, k1: -0.05, k2: 0.0, p1: 0.0, p2: 0.0}

Any step may also give ``probability: p`` (0–1): it then applies to each sample with that
probability, drawn per sample like its parameters (recorded as ``applied``).

For sequences, ``motion_blur`` with ``exposure_s`` blurs each frame along the image velocity of
the receiver's label point, from the trajectory (finite differences over the frame times).
Bad input (an unknown kind or key, a value out of range, a clean dataset without depth for
haze, an ``--out`` that is not empty) is refused with one line and exit 2 before anything is
written.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import yaml

from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.card import write_card
from stereo_lightning.dataset.depth import read_depth
from stereo_lightning.dataset.frame_records import append_frame
from stereo_lightning.dataset.lock import process_alive
from stereo_lightning.dataset.manifest import (
    MANIFEST_DIR,
    schema_for,
    shard_name,
    write_shard,
)
from stereo_lightning.errors import InputError, check_writable_folder, exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.studio import degradations as ops
from stereo_lightning.studio.plain_yaml import read_plain_yaml
from stereo_lightning.studio.seeding import generator

# kind → {parameter: (low, high) of what is allowed}; lists are fixed-length colour triples.
PARAMETERS = {
    "sensor_noise": {"full_well_e": (0.0, 1e7), "read_sigma_dn": (0.0, 64.0)},
    "exposure": {"gain": (0.0, 16.0), "gamma": (0.1, 10.0)},
    "motion_blur": {
        "length_px": (0.0, 64.0),
        "angle_deg": (-360.0, 360.0),
        "exposure_s": (0.0, 1.0),
    },
    "haze": {"beta_per_m": (0.0, 1.0), "airlight": (0.0, 1.0)},
    "jpeg": {"quality": (1.0, 100.0)},
    "lens_distortion": {"k1": (-1.0, 1.0), "k2": (-1.0, 1.0), "p1": (-0.1, 0.1), "p2": (-0.1, 0.1)},
}
DEFAULTS = {
    "sensor_noise": {"full_well_e": 0.0, "read_sigma_dn": 0.0},
    "exposure": {"gain": 1.0, "gamma": 1.0},
    "motion_blur": {"length_px": 0.0, "angle_deg": 0.0},
    "haze": {"airlight": [0.8, 0.82, 0.85]},
    "jpeg": {},
    "lens_distortion": {"k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0},
}
REQUIRED = {"haze": ("beta_per_m",), "jpeg": ("quality",)}


class DegradeError(InputError):
    """Bad input: the message is the one line printed."""


# Bump when a change to this module changes the bytes it writes (the per-frame pipeline,
# seeding, PNG settings); the operations themselves are versioned by their source below.
PIPELINE_VERSION = 1


def code_version() -> str:
    """A hash of what makes a degraded image: the operations' code (``degradations``) and
    ``PIPELINE_VERSION``. Caches of degraded images name it, so a fixed degradation is never
    served from a stale copy, while an edit that changes no pixel (an import) keeps them."""
    import hashlib

    code = Path(ops.__file__).read_bytes() + f"|pipeline {PIPELINE_VERSION}".encode()
    return hashlib.sha256(code).hexdigest()[:16]


def load_degradation_config(path: Path) -> dict:
    try:
        raw = read_plain_yaml(path)
    except (OSError, yaml.YAMLError) as error:
        raise DegradeError(f"{path}: unreadable degradation config ({error})") from None
    if not isinstance(raw, dict):
        raise DegradeError(f"{path}: expected a mapping with a 'degradations' list")
    unknown = sorted(set(raw) - {"name", "seed", "degradations"})
    if unknown:
        raise DegradeError(f"{unknown[0]}: unknown config key")
    steps = raw.get("degradations")
    if not isinstance(steps, list) or not steps:
        raise DegradeError("degradations: give a non-empty list")
    return {
        "name": raw.get("name"),
        "seed": raw.get("seed"),
        "degradations": [_check_step(i, step) for i, step in enumerate(steps)],
    }


def _check_step(index: int, step) -> dict:
    where = f"degradations[{index}]"
    if not isinstance(step, dict) or "kind" not in step:
        raise DegradeError(f"{where}: expected a mapping with a 'kind'")
    kind = step["kind"]
    if kind not in PARAMETERS:
        raise DegradeError(
            f"{where}.kind: unknown degradation {kind!r} (one of {', '.join(ops.KINDS)})"
        )
    allowed = {**PARAMETERS[kind], "probability": (0.0, 1.0)}
    checked = {"kind": kind, **DEFAULTS[kind]}
    for key, value in step.items():
        if key == "kind":
            continue
        if key == "probability" and isinstance(value, list):
            raise DegradeError(f"{where}.probability: expected a number in [0, 1]")
        if key not in allowed:
            raise DegradeError(
                f"{where}.{key}: unknown key for {kind} (one of {', '.join(allowed)})"
            )
        checked[key] = _check_value(f"{where}.{key}", value, allowed[key], key == "airlight")
    for key in REQUIRED.get(kind, ()):
        if key not in checked:
            raise DegradeError(f"{where}.{key}: required for {kind}")
    return checked


def _check_value(where: str, value, bounds: tuple[float, float], colour: bool):
    low, high = bounds
    values = value if isinstance(value, list) else [value]
    if colour and len(values) != 3:
        raise DegradeError(f"{where}: expected an [r, g, b] colour in [0, 1], got {value!r}")
    if not colour and isinstance(value, list) and len(value) != 2:
        raise DegradeError(f"{where}: expected a number or [low, high], got {value!r}")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise DegradeError(f"{where}: expected a finite number, got {v!r}")
        if not low <= v <= high:
            raise DegradeError(f"{where}: {v!r} is outside [{low:g}, {high:g}]")
    if not colour and isinstance(value, list) and value[0] > value[1]:
        raise DegradeError(f"{where}: low {value[0]!r} exceeds high {value[1]!r}")
    return value


def draw_parameters(step: dict, rng: np.random.Generator) -> dict:
    """One sample's parameters: ranges drawn uniformly, numbers kept. With a ``probability``,
    whether the step applies to this sample is drawn first (``applied``)."""
    drawn = {}
    if "probability" in step:
        drawn["applied"] = bool(rng.random() < step["probability"])
    for key, value in step.items():
        if key in ("kind", "probability"):
            continue
        if isinstance(value, list) and key != "airlight":
            drawn[key] = float(rng.uniform(value[0], value[1]))
        else:
            drawn[key] = value
    return drawn


def image_velocity(rows: list[dict], focal_px: float, camera_y: float) -> dict[int, tuple]:
    """sample_id → (du/dt, dv/dt) in px/s of the label point, from each sequence's positions."""
    by_sequence: dict[int, list[dict]] = {}
    for row in rows:
        by_sequence.setdefault(row["sequence_id"], []).append(row)
    velocity = {}
    for frames in by_sequence.values():
        frames.sort(key=lambda r: r["frame_index"])
        if len(frames) < 2:
            velocity[frames[0]["sample_id"]] = (0.0, 0.0)
            continue
        t = np.array([r["time"] for r in frames])
        xyz = np.array([[r["x"], r["y"], r["z"]] for r in frames])
        v = np.gradient(xyz, t, axis=0)
        for row, (x, y, z), (vx, vy, vz) in zip(frames, xyz, v, strict=True):
            du = -focal_px * (vy * x - (y - camera_y) * vx) / x**2
            dv = -focal_px * (vz * x - z * vx) / x**2
            velocity[row["sample_id"]] = (float(du), float(dv))
    return velocity


def degrade_image(image, steps, parameters, rig, depth, rng_for) -> np.ndarray:
    for index, (step, params) in enumerate(zip(steps, parameters, strict=True)):
        kind = step["kind"]
        if not params.get("applied", True):
            continue
        if kind == "sensor_noise":
            image = ops.sensor_noise(
                image, rng_for(index), params["full_well_e"], params["read_sigma_dn"]
            )
        elif kind == "exposure":
            image = ops.exposure(image, params["gain"], params["gamma"])
        elif kind == "motion_blur":
            image = ops.motion_blur(image, params["length_px"], params["angle_deg"])
        elif kind == "haze":
            image = ops.haze(image, depth, params["beta_per_m"], tuple(params["airlight"]))
        elif kind == "jpeg":
            image = ops.jpeg(image, round(params["quality"]))
        else:
            image = ops.lens_distortion(
                image, rig["focal_px"], rig["principal_point_px"],
                params["k1"], params["k2"], params["p1"], params["p2"],
            )  # fmt: skip
    return image


def _read_png(clean: Dataset, relative: str) -> np.ndarray:
    """A clean image, checked against its frame record first: a swapped one would carry its
    labels into the degraded copy, whose fresh records would then vouch for it."""
    import cv2

    raw = np.frombuffer(clean.image_bytes(relative), dtype=np.uint8)
    image = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
    if image is None:
        raise DegradeError(f"{clean.root / relative}: missing or unreadable image")
    return image[..., ::-1]


def _write_png(image: np.ndarray, path: Path) -> None:
    import cv2

    ok, data = cv2.imencode(".png", image[..., ::-1])
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {path}")
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    tmp.write_bytes(data.tobytes())
    os.replace(tmp, path)


def degrade_frame(job: dict) -> tuple[int, dict]:
    """Degrade one frame's two images into the output; returns its drawn parameters."""
    row, steps, seed, clean, out, rig = (
        job[k] for k in ("row", "steps", "seed", "clean", "out", "rig")
    )
    sample = row["sample_id"]
    parameters = []
    for index, step in enumerate(steps):
        params = draw_parameters(step, generator(seed, sample, f"degrade/{index}/{step['kind']}"))
        if step["kind"] == "motion_blur" and "exposure_s" in params:
            du, dv = job["velocity"]
            params["length_px"] = float(np.hypot(du, dv) * params["exposure_s"])
            params["angle_deg"] = float(np.degrees(np.arctan2(-dv, du)))
        parameters.append(params)
    dataset = Dataset(clean)  # per frame: its sequence folder's records read once
    for side in ("left", "right"):
        image = _read_png(dataset, row[f"{side}_path"])
        depth = None
        if any(s["kind"] == "haze" for s in steps):
            depth = read_depth(clean / row[f"{side}_depth_path"])

        def rng_for(index, side=side):
            return generator(seed, sample, f"degrade/{index}/{steps[index]['kind']}/{side}")

        degraded = degrade_image(image, steps, parameters, rig, depth, rng_for)
        target = out / row[f"{side}_path"]
        target.parent.mkdir(parents=True, exist_ok=True)
        _write_png(degraded, target)
    append_frame(out, [row["left_path"], row["right_path"]])
    return sample, {"sample_id": sample, "parameters": parameters}


def prepare(args) -> dict:
    clean = Path(args.data)
    card = Dataset(clean).card_or_raise(
        DegradeError, f"{clean}: no dataset card (dataset.json); render it first"
    )
    config = load_degradation_config(args.config)
    table = Dataset(clean).manifest()
    if (
        any(s["kind"] == "haze" for s in config["degradations"])
        and table["left_depth_path"].null_count
    ):
        raise DegradeError(
            f"{clean}: haze needs the depth pass; render the clean set with render.depth: true"
        )
    table = select_rows(table, getattr(args, "split", None), getattr(args, "limit", None))
    for index, step in enumerate(config["degradations"]):
        if step["kind"] == "lens_distortion":
            check_invertible(index, step, card["camera"])
    out = Path(args.out)
    refuse_destructive_output(out, [clean, args.config])
    if out.exists() and any(out.iterdir()):
        raise DegradeError(f"--out {out}: exists and is not empty; choose another folder")
    if args.workers < 1:
        raise DegradeError(f"--workers: must be >= 1, got {args.workers}")
    return {"clean": clean, "card": card, "config": config, "table": table, "out": out}


def check_invertible(index: int, step: dict, rig: dict) -> None:
    """Brown–Conrady's radial part folds back beyond the radius where d(r·(1 + k1 r² + k2 r⁴))/dr
    reaches zero; past it no ideal point maps to the pixel and the image would be made up. The
    whole image (out to its corners) must lie inside that radius."""
    width, height = rig["resolution"]
    corner = float(np.hypot(width / 2, height / 2) / rig["focal_px"])  # normalised radius
    r = np.linspace(0.0, corner, 256)
    for k1 in np.atleast_1d(step["k1"]):
        for k2 in np.atleast_1d(step["k2"]):
            if np.any(1 + 3 * k1 * r**2 + 5 * k2 * r**4 <= 0):
                raise DegradeError(
                    f"degradations[{index}]: k1 = {k1:g}, k2 = {k2:g} fold the image back "
                    f"before its corners (normalised radius {corner:.2f}); use a smaller |k1|"
                )


def select_rows(table: pa.Table, split: str | None, limit: int | None) -> pa.Table:
    """The rows of one split (all when None), cut to its first ``limit`` sequences (a pair set's
    samples are sequences of one frame) in sample order, so a limited copy is always the same
    samples."""
    if split is not None:
        names = set(table["split"].to_pylist())
        if split not in names:
            raise DegradeError(f"--split {split}: not in the dataset (it has {sorted(names)})")
        table = table.filter(pc.equal(table["split"], split))
    if limit is not None:
        if limit < 1:
            raise DegradeError(f"--limit: must be >= 1, got {limit}")
        table = table.sort_by("sample_id")
        keep = list(dict.fromkeys(table["sequence_id"].to_pylist()))[:limit]
        table = table.filter(pc.is_in(table["sequence_id"], pa.array(keep)))
    return table


def copied_split_counts(rows: list[dict]) -> dict[str, dict[str, int]]:
    """Sequences and frames per split of what was copied (the card's ``splits``)."""
    counts: dict[str, dict[str, int]] = {}
    seen: set[int] = set()
    for row in rows:
        entry = counts.setdefault(row["split"], {"sequences": 0, "frames": 0})
        entry["frames"] += 1
        if row["sequence_id"] not in seen:
            seen.add(row["sequence_id"])
            entry["sequences"] += 1
    return dict(sorted(counts.items()))


def run(args) -> Path:
    """Degrade into a hidden folder beside ``--out`` and rename it when whole: a failure
    (a damaged source image, a full disk) leaves nothing that would block the retry."""
    job = prepare(args)
    final = job["out"]
    check_writable_folder(final.parent)
    remove_dead_stagings(final)
    staging = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        _degrade_into(staging, job, args)
        if final.exists():
            final.rmdir()  # prepare() let only an empty folder through
        os.replace(staging, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final


def remove_dead_stagings(final: Path) -> None:
    """The hidden folders killed degrades into ``final`` left (named by their process): a
    running one's is left alone."""
    prefix = f".{final.name}.tmp-"
    for staging in final.parent.glob(f"{glob.escape(prefix)}*"):
        pid = staging.name.removeprefix(prefix)
        if pid.isdigit() and not process_alive(int(pid)):
            shutil.rmtree(staging, ignore_errors=True)


def _degrade_into(out: Path, job: dict, args) -> None:
    clean, card, config, table = (job[k] for k in ("clean", "card", "config", "table"))
    seed = int(config["seed"] if config["seed"] is not None else card["seed"])
    name = config["name"] or f"{card['name']}-degraded"
    rig = card["camera"]
    rows = table.to_pylist()
    velocity = image_velocity(rows, rig["focal_px"], 0.0)
    steps = config["degradations"]
    work = [
        {"row": row, "steps": steps, "seed": seed, "clean": clean, "out": out, "rig": rig,
         "velocity": velocity[row["sample_id"]]}
        for row in rows
    ]  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    if args.workers == 1:
        drawn = dict(map(degrade_frame, work))
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            drawn = dict(pool.map(degrade_frame, work, chunksize=16))
    kinds = [s["kind"] for s in steps]
    table = table.set_column(
        table.schema.get_field_index("degradations"),
        "degradations",
        pa.array([[*r["degradations"], *kinds] for r in rows], pa.list_(pa.string())),
    )
    params = pa.array([json.dumps(drawn[r["sample_id"]]["parameters"]) for r in rows])
    table = table.append_column("degradation_parameters", params)
    schema = schema_for(name).append(pa.field("degradation_parameters", pa.string()))
    write_shard(table.cast(schema), out / MANIFEST_DIR / shard_name(0, 1))
    for extra in ("receiver_points.npy", "receiver_points.ply"):
        if (clean / extra).exists():
            shutil.copyfile(clean / extra, out / extra)
    write_card(
        out,
        {
            **card,
            "name": name,
            "degraded_from": {"name": card["name"], "path": str(clean), "seed": card["seed"]},
            "degradation_config": config,
            "degradation_seed": seed,
            "degradations": sorted({*card.get("degradations", []), *kinds}),
            "splits": copied_split_counts(rows),
            # What was copied (--limit copies fewer), not the clean card's totals.
            "frames": len(rows),
            "sequences": len({row["sequence_id"] for row in rows}),
            "created_by": " ".join(
                [program("python -m stereo_lightning.studio.degrade"), *sys.argv[1:]]
            ),
        },
    )


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.studio.degrade"),
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--data", required=True, help="the clean dataset folder")
    p.add_argument("--config", required=True, help="degradation config YAML")
    p.add_argument("--out", required=True, help="a new (or empty) folder for the degraded set")
    p.add_argument(
        "--workers", type=int, default=1, help="processes (the bytes do not depend on it)"
    )
    p.add_argument("--split", help="copy only this split (default: all)")
    p.add_argument(
        "--limit", type=int, help="copy only the first N sequences (pairs) of what is copied"
    )
    return p


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    out = run(args)
    print(f"degraded dataset in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

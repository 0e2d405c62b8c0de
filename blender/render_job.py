"""Executing a plan: output-folder checks, the resumable render loop, workers, the manifest.

The parent process never renders when it has workers: it checks the input, writes the card,
starts K child processes of the same interpreter (or Blender executable), each rendering a
disjoint part of the shard's sequences, and finally writes the shard's manifest from the plan.
Nothing here imports bpy at module level, so a parent with workers never holds bpy and never
forks a process that does.

Resumability: every file is rendered to a temporary name in its final folder, checked (a
zero-byte or truncated image is refused) and renamed (atomic on POSIX), and then its size and
SHA-256 are recorded beside it (stereo_lightning.dataset.frame_records). A frame is complete when
every file matches its record; complete frames are never rendered again, and a frame whose file
was cut short or changed is rendered again. The manifest shard is written (atomically) only
when every frame of the shard is complete. One render at a time per shard and folder
(stereo_lightning.dataset.lock), and the card written once for all shards under the card lock
(``start_dataset``: shards of a job array start in any order, at the same instant); a write
that fails for lack of space or permission ends the run with one line naming the folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa

from stereo_lightning import errors
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset import card as cards
from stereo_lightning.dataset.frame_records import (
    BrokenFile,
    append_frame,
    check_image,
    frame_verified,
    load_records,
)
from stereo_lightning.dataset.lock import CardLock, LockHeld, RenderLock, other_renders
from stereo_lightning.dataset.manifest import (
    CARD_NAME,
    MANIFEST_DIR,
    SHARD_FILE,
    manifest_dataset_name,
    shard_is_current,
    shard_name,
    write_shard,
)
from stereo_lightning.studio import seeding
from stereo_lightning.studio.config import (
    ConfigError,
    StudioConfig,
    check_assets,
    config_from_dict,
    load_config,
    parse_resolution,
    with_overrides,
)
from stereo_lightning.studio.model_cloud import cloud_names, receiver_cloud, save_cloud
from stereo_lightning.studio.plan import PATH_COLUMNS, build_plan, shard_sequences
from stereo_lightning.studio.receivers import families_of
from stereo_lightning.studio.rig_error import MANIFEST_COLUMNS as RIG_ERROR_COLUMNS
from stereo_lightning.studio.rig_error import RightCameraError
from stereo_lightning.studio.scene_draws import SceneDraw

SCRIPT = Path(__file__).resolve().parent / "render_sequences.py"
TEMP_PREFIX = ".tmp-"
# What a render leaves at the folder's top: temporary files, its locks, and the card's own
# temporaries (another shard may be writing the card this instant).
OWN_PREFIXES = (TEMP_PREFIX, ".render-", f".{CARD_NAME}.tmp-", f".{cards.HUMAN_CARD_NAME}.tmp-")


# The project's own error classes (stereo_lightning/errors.py), under the names the render's
# callers use: bad input or a folder held by another render; an --out that cannot be written.
InputError = errors.InputError
OutputError = errors.OutputError


WRITE_ERRORS = errors.WRITE_ERRNOS  # the project's one list (stereo_lightning/errors.py)


def output_error(folder: Path, error: OSError) -> OutputError:
    return OutputError(f"cannot write into {folder}: {error.strerror or error}")


@dataclass(frozen=True)
class Job:
    config: StudioConfig  # seed resolved
    config_path: Path
    out: Path
    shard: tuple[int, int]  # (I, N)
    workers: int
    resume: bool
    plan: pa.Table  # the shard's rows
    command: list[str]


# ---------------------------------------------------------------------------------------------
# Input


def parse_fraction(text: str, option: str) -> tuple[int, int]:
    """'I/N' with 0 <= I < N."""
    match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text or "")
    if not match or not int(match.group(1)) < int(match.group(2)):
        raise InputError(f"{option}: expected I/N with 0 <= I < N, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def load_job_config(args) -> StudioConfig:
    resolved = getattr(args, "resolved_config", None)
    if resolved:  # a worker: its parent's config, as the parent resolved it
        config = config_from_dict(json.loads(Path(resolved).read_text()))
        check_assets(config)
        return config
    overrides = {
        "count": args.count,
        "seed": args.seed,
        "camera.resolution": list(parse_resolution(args.resolution)) if args.resolution else None,
        "render.engine": args.engine,
    }
    config = load_config(args.config, overrides)
    check_assets(config)
    return config


# A plan of more sequences than this takes seconds or more (minutes for millions): it shows
# its progress, so a big count is not mistaken for a hang.
PLAN_PROGRESS_FROM = 10_000


def prepare(args, command: list[str], worker: tuple[int, int] | None = None, progress=None) -> Job:
    """Everything that can refuse the run, checked before anything is written. A worker
    (k of K) trusts its parent, which checked the folder and wrote the card, and plans only
    its own part of the shard. ``progress`` (tqdm's signature) shows a long plan's progress."""
    inspect_output = worker is None
    config = load_job_config(args)
    shard = parse_fraction(args.shard, "--shard") if args.shard else (0, 1)
    if args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    out = Path(args.out)
    existing = _inspect_output(out, config, shard) if inspect_output else None
    if config.seed is None:
        # A config without a seed gets one drawn now and recorded; a resumed run reuses it.
        seed = existing["seed"] if existing else seeding.draw_dataset_seed()
        config = with_overrides(config, {"seed": seed})
    if existing and _replaceable(out, existing, config):
        existing = None  # start_dataset replaces it
    if existing:
        _refuse_another_dataset(out, existing, config)
    sequences = shard_sequences(config.count, *shard)
    if worker is not None:
        sequences = worker_sequences(sequences, *worker)
    bar = None
    if progress is not None and len(sequences) >= PLAN_PROGRESS_FROM:
        bar = progress(total=len(sequences), desc=f"{config.name}: planning", unit="sequence")
    try:
        plan = build_plan(config, sequences, on_sequence=bar.update if bar else None)
    finally:
        if bar:
            bar.close()
    if inspect_output and existing and not args.resume and _shard_started(out, shard, plan):
        raise InputError(
            f"{out} already holds dataset {config.name!r}; pass --resume to continue it or "
            f"choose another --out"
        )
    return Job(
        config,
        Path(args.config).resolve(),
        out,
        shard,
        min(args.workers, max(1, len(sequences))),  # a worker per sequence at most
        args.resume,
        plan,
        command,
    )


def _inspect_output(out: Path, config: StudioConfig, shard: tuple[int, int]) -> dict | None:
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    errors.check_no_file_in_the_way(out)  # said now, not by the lock's mkdir
    if not out.is_dir():
        return None
    card = Dataset(out).card(required=False)
    found = manifest_dataset_name(out)
    if found is not None and found != config.name:
        raise InputError(f"{out} holds dataset {found!r} (manifest), not {config.name!r}")
    # Only a render's own leftovers (a stale lock, temporary files) may be there without a
    # card; anything else, hidden files such as .git/ included, belongs to someone else...
    if card is None and any(not p.name.startswith(OWN_PREFIXES) for p in out.iterdir()):
        # ...unless a sibling shard, started at the same instant, is writing the card and its
        # README now: look again once it lets go of the card lock.
        with CardLock(out):
            card = Dataset(out).card(required=False)
        if card is None:
            raise InputError(
                f"{out} is not empty and holds no {CARD_NAME}; refusing to write into it"
            )
    if card is None:
        return None
    if card["name"] != config.name and _holds_frames(out):
        raise InputError(f"{out} holds dataset {card['name']!r}, not {config.name!r}")
    for path in (out / MANIFEST_DIR).glob("shard-*.parquet"):
        match = SHARD_FILE.match(path.name)
        if match and int(match.group(2)) != shard[1]:
            raise InputError(
                f"{out} was rendered in {int(match.group(2))} shards ({path.name}); "
                f"use --shard I/{int(match.group(2))}"
            )
    return card


def _holds_frames(out: Path) -> bool:
    """Whether any frame file or manifest shard of a render is in ``out``."""
    images = out / "images"
    frame = next((p for p in images.rglob("*") if p.is_file()), None) if images.is_dir() else None
    return frame is not None or any((out / MANIFEST_DIR).glob("shard-*.parquet"))


def _replaceable(out: Path, card: dict, config: StudioConfig) -> bool:
    """A first attempt that failed before its first frame (a resolution the renderer could not
    allocate, a receiver model Blender could not read) left a card and nothing else: a
    corrected retry, under another config or name, replaces it."""
    another = card["name"] != config.name or cards.config_mismatch(card, config)
    return bool(another) and not _holds_frames(out) and not other_renders(out)


def _refuse_another_dataset(out: Path, card: dict, config: StudioConfig) -> None:
    if card["name"] != config.name:
        raise InputError(f"{out} holds dataset {card['name']!r}, not {config.name!r}")
    differs = cards.config_mismatch(card, config)
    if differs:
        before = _lookup(card["config"], differs)
        now = _lookup(config.to_dict(), differs)
        raise InputError(
            f"{out} holds a different dataset ({card['name']!r}): {differs} is "
            f"{before!r} there, {now!r} here; choose another --out"
        )


def _forget_frameless_dataset(out: Path) -> None:
    for name in (CARD_NAME, cards.HUMAN_CARD_NAME):
        (out / name).unlink(missing_ok=True)
    for cloud in out.glob("receiver_points*"):
        cloud.unlink()
    images = out / "images"
    for folder in sorted(images.rglob("*"), reverse=True) if images.is_dir() else ():
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()  # the failed attempt's empty sequence folders, deepest first
    if images.is_dir() and not any(images.iterdir()):
        images.rmdir()


def start_dataset(job: Job) -> dict | None:
    """The card, written once for all shards of the plan: under the card lock, whichever
    shard comes first writes it; the others, started at the same instant or later, wait and
    then find it and check it is their plan's. Returns the card that was there before."""
    with CardLock(job.out):
        card = Dataset(job.out).card(required=False)
        if card is not None and _replaceable(job.out, card, job.config):
            _forget_frameless_dataset(job.out)
            card = None
        if card is None:
            cards.write_card(job.out, cards.build_card(job.config, None, job.command))
            return None
        _refuse_another_dataset(job.out, card, job.config)
        return card


def _lookup(plain: dict, dotted: str):
    node = plain
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _shard_started(out: Path, shard: tuple[int, int], plan: pa.Table) -> bool:
    """Whether this shard wrote anything yet. Without sharding any existing dataset counts;
    with it, other shards of the same dataset may already be there."""
    if shard[1] == 1:
        return True
    if (out / MANIFEST_DIR / shard_name(*shard)).exists():
        return True
    return any((out / path).exists() for path in plan.column("left_path").to_pylist())


# ---------------------------------------------------------------------------------------------
# Frames


def frame_files(row: dict) -> list[str]:
    return [row[column] for column in PATH_COLUMNS if row[column] is not None]


class FrameLedger:
    """Which frames of an output folder are complete, from the records beside the images.

    A frame found complete stays complete for the ledger's life (the shard's lock keeps other
    renders out), so one ledger serves a whole run and hashes each complete frame once; a frame
    not yet complete is checked against its folder's records as they are now, since a worker
    process may have written it since."""

    def __init__(self, out: Path):
        self.out = out
        self._complete: set[int] = set()

    def complete(self, row: dict) -> bool:
        if row["sample_id"] in self._complete:
            return True
        files = frame_files(row)
        records = load_records((self.out / files[0]).parent)
        if not frame_verified(self.out, files, records):
            return False
        self._complete.add(row["sample_id"])
        return True


def _check_written(temp: Path, folder: Path) -> None:
    """A file the scene wrote must be a whole image; an empty or cut-short one on a full disk
    is a write error (the renderer does not always report it)."""
    try:
        check_image(temp)
    except BrokenFile as error:
        temp.unlink(missing_ok=True)
        if shutil.disk_usage(folder).free < 1 << 20:
            raise OutputError(f"cannot write into {folder}: no space left on device") from None
        raise RuntimeError(f"the scene wrote a broken file: {error}") from None


def temp_name(final: Path) -> Path:
    """Same folder (so the rename is atomic), same extension (so Blender writes that format)."""
    return final.with_name(f"{TEMP_PREFIX}{os.getpid()}-{final.name}")


def remove_stale_temps(folder: Path) -> None:
    """Leftovers of a killed render of this sequence; only this process owns the folder now."""
    if folder.is_dir():
        for path in folder.iterdir():
            if path.name.startswith(TEMP_PREFIX):
                path.unlink(missing_ok=True)


def render_rows(
    out: Path,
    rows: Iterable[dict],
    make_scene: Callable[[], object],
    on_scene: Callable[[object], None] = lambda scene: None,
    on_frame: Callable[[dict], None] = lambda row: None,
    should_stop: Callable[[], bool] = lambda: False,
    ledger: FrameLedger | None = None,
) -> int:
    """Render every incomplete frame of ``rows``; returns how many were rendered. The scene is
    built on first need, so a fully complete part never starts Blender's scene."""
    scene = None
    cleaned: set[str] = set()
    rendered = 0
    ledger = ledger or FrameLedger(out)
    for row in rows:
        if ledger.complete(row):
            continue
        if should_stop():
            break
        folder = (out / row["left_path"]).parent
        try:
            if str(folder) not in cleaned:
                remove_stale_temps(folder)
                folder.mkdir(parents=True, exist_ok=True)
                cleaned.add(str(folder))
            if scene is None:
                scene = make_scene()
                on_scene(scene)
            _render_frame(out, row, scene, folder)
        except OSError as error:
            if error.errno in WRITE_ERRORS:
                raise output_error(folder, error) from None
            raise
        rendered += 1
        on_frame(row)
    return rendered


def _render_frame(out: Path, row: dict, scene, folder: Path) -> None:
    """Render one frame to temporary names, check, rename, record."""
    finals = {column: out / row[column] for column in PATH_COLUMNS if row[column] is not None}
    temps = {column: temp_name(path) for column, path in finals.items()}
    scene.render_pair(
        position=(row["x"], row["y"], row["z"]),
        rotation_deg=(row["roll"], row["pitch"], row["yaw"]),
        left=temps["left_path"],
        right=temps["right_path"],
        left_depth=temps.get("left_depth_path"),
        right_depth=temps.get("right_depth_path"),
        left_mask=temps.get("left_mask_path"),
        right_mask=temps.get("right_mask_path"),
        right_error=RightCameraError.from_values(row[c] for c in RIG_ERROR_COLUMNS),
        scene_draw=SceneDraw.from_row(row),
        receiver_family=row["receiver_family"],
    )
    for temp in temps.values():
        if not temp.is_file():
            raise RuntimeError(f"the scene did not write {temp}")
        _check_written(temp, folder)
    for column, temp in temps.items():
        os.replace(temp, finals[column])
    append_frame(out, frame_files(row))


def real_scene_factory(config: StudioConfig) -> Callable[[], object]:
    def make():
        from blender.scene import StudioScene  # imports bpy: only where frames are rendered

        return StudioScene(config, workbench_aa=config.render.workbench_aa)

    return make


# ---------------------------------------------------------------------------------------------
# Parent: card, workers, manifest


def run(job: Job, make_scene: Callable[[], object], progress=None) -> int:
    """Render the job's shard under its lock; returns the process exit code."""
    lock = RenderLock(job.out, job.shard)
    try:
        lock.acquire()
    except LockHeld as error:
        raise InputError(str(error)) from None
    except OSError as error:
        if error.errno not in WRITE_ERRORS:
            raise
        if _complete_and_current(job):  # a finished dataset on read-only storage
            return 0
        raise output_error(job.out, error) from None
    try:
        return _run_locked(job, make_scene, progress)
    except OSError as error:
        if error.errno in WRITE_ERRORS:
            raise output_error(job.out, error) from None
        raise
    finally:
        lock.release()


def _run_locked(job: Job, make_scene: Callable[[], object], progress=None) -> int:
    config, out = job.config, job.out
    rows = job.plan.to_pylist()
    existing_card = start_dataset(job)
    write_missing_clouds(out, config)
    ledger = FrameLedger(out)  # one for the whole run: each complete frame is hashed once
    done = sum(ledger.complete(row) for row in rows)
    blender_version = (existing_card or {}).get("blender_version")
    bar = progress(total=len(rows), initial=done, desc=config.name) if progress else None
    try:
        if done < len(rows):
            if job.workers == 1:
                versions = []
                render_rows(
                    out,
                    rows,
                    make_scene,
                    on_scene=lambda scene: versions.append(scene.blender_version),
                    on_frame=lambda row: bar and bar.update(1),
                    ledger=ledger,
                )
                blender_version = versions[0] if versions else blender_version
            else:
                found = _run_workers(job, lambda: bar and bar.update(1))
                blender_version = found or blender_version
    finally:
        if bar:
            bar.close()
    missing = [row for row in rows if not ledger.complete(row)]
    if missing:
        print(
            f"render_sequences: {len(missing)} frame(s) missing after rendering, first "
            f"{frame_files(missing[0])[0]}",
            file=sys.stderr,
        )
        return 1
    shard_path = out / MANIFEST_DIR / shard_name(*job.shard)
    if not shard_is_current(shard_path, job.plan):  # a complete dataset needs no write
        write_shard(job.plan, shard_path)
    if not blender_version and not Dataset(out).card().get("blender_version"):
        # Every frame was there already (a render killed after its frames, before its card
        # was finished): ask Blender itself rather than leave the card without a version.
        blender_version = blender_version_of_this_interpreter()
    if blender_version and Dataset(out).card().get("blender_version") != blender_version:
        with CardLock(out):  # another shard may be adding it too
            cards.write_card(out, {**Dataset(out).card(), "blender_version": blender_version})
    return 0


STALE_TEMP_S = 60.0


def write_missing_clouds(out: Path, config: StudioConfig) -> None:
    """The geometry ICP aligns to (the classical baseline), as rendered: part of the dataset as
    much as its frames, so a resumed render writes whichever file a kill or a full disk left
    out (and removes the temporary it left)."""
    families = families_of(config)
    if not families:
        return
    wanted = [(None, families[0])] + [(name, name) for name in families if len(families) > 1]
    # A temporary older than a minute is a killed writer's (a cloud is written in well under a
    # second); a younger one may be another shard's, writing now into the same folder.
    for stale in out.glob(".receiver_points*.tmp-*"):
        if time.time() - stale.stat().st_mtime > STALE_TEMP_S:
            stale.unlink(missing_ok=True)
    for label, family in wanted:
        if not all((out / name).is_file() for name in cloud_names(label)):
            save_cloud(receiver_cloud(family=family), out, family=label)


def blender_version_of_this_interpreter() -> str | None:
    """The version of the Blender this render runs with, from a child process (the parent
    never imports bpy itself); None if it cannot tell."""
    code = "import bpy; print('BLENDER_VERSION=' + bpy.app.version_string)"
    command = worker_command([])
    if command[0] == sys.executable:
        command = [sys.executable, "-c", code]
    else:  # a Blender executable: the same binary, evaluating the line
        command = [command[0], "-b", "--factory-startup", "--python-expr", code]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return None
    for line in result.stdout.splitlines():
        if line.startswith("BLENDER_VERSION="):
            return line.removeprefix("BLENDER_VERSION=").strip()
    return None


def _complete_and_current(job: Job) -> bool:
    ledger = FrameLedger(job.out)
    rows = job.plan.to_pylist()
    shard_path = job.out / MANIFEST_DIR / shard_name(*job.shard)
    return all(ledger.complete(row) for row in rows) and shard_is_current(shard_path, job.plan)


def worker_command(args_for_worker: list[str]) -> list[str]:
    """The same program in a fresh process: Blender's executable when we run inside Blender
    (its Python cannot run scripts by itself), otherwise the same Python interpreter."""
    bpy = sys.modules.get("bpy")
    binary = getattr(getattr(bpy, "app", None), "binary_path", "") if bpy else ""
    if binary and Path(binary).name.startswith("blender"):
        return [
            binary,
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "-P",
            str(SCRIPT),
            "--",
            *args_for_worker,
        ]
    return [sys.executable, str(SCRIPT), *args_for_worker]


def _worker_args(job: Job, index: int, progress_fd: int, resolved: Path) -> list[str]:
    """The worker takes the parent's resolved config (``resolved``, JSON) as it is."""
    return [
        "--config",
        str(job.config_path),
        "--resolved-config",
        str(resolved),
        "--out",
        str(job.out),
        "--shard",
        f"{job.shard[0]}/{job.shard[1]}",
        "--worker",
        f"{index}/{job.workers}",
        "--progress-fd",
        str(progress_fd),
    ]


def worker_environment(workers: int, cores: int | None = None) -> dict[str, str]:
    """A worker's environment. Mesa's llvmpipe rasteriser (Workbench's OpenGL here) starts one
    thread per core in every process: K workers would run K× that many on the same cores,
    preempting each other inside every draw. Each gets its share of the cores instead, unless
    the caller set LP_NUM_THREADS itself."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if "LP_NUM_THREADS" not in env:
        cores = cores or len(os.sched_getaffinity(0))
        env["LP_NUM_THREADS"] = str(max(1, cores // workers))
    return env


def _run_workers(job: Job, on_frame: Callable[[], None]) -> str | None:
    procs, readers, logs, versions = [], [], [], []
    resolved_file = tempfile.NamedTemporaryFile("w", suffix=".json", delete=False)
    with resolved_file:
        json.dump(job.config.to_dict(), resolved_file)
    resolved = Path(resolved_file.name)
    try:
        for index in range(job.workers):
            read_fd, write_fd = os.pipe()
            log = tempfile.TemporaryFile(mode="w+")
            proc = subprocess.Popen(
                worker_command(_worker_args(job, index, write_fd, resolved)),
                stdout=subprocess.DEVNULL,
                stderr=log,
                pass_fds=(write_fd,),
                env=worker_environment(job.workers),
            )
            os.close(write_fd)
            reader = threading.Thread(
                target=_read_progress, args=(read_fd, on_frame, versions), daemon=True
            )
            reader.start()
            procs.append(proc)
            readers.append(reader)
            logs.append(log)
        failed = None
        for index, proc in enumerate(procs):
            if proc.wait() != 0 and failed is None:
                failed = index
                for other in procs:
                    if other.poll() is None:
                        other.terminate()
        for reader in readers:
            reader.join()
        if failed is not None:
            logs[failed].seek(0)
            lines = [line.strip() for line in logs[failed].read().splitlines() if line.strip()]
            reason = lines[-1] if lines else f"exit code {procs[failed].returncode}"
            raise RuntimeError(f"worker {failed} failed: {reason}")
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
        for log in logs:
            log.close()
        resolved.unlink(missing_ok=True)
    return versions[0] if versions else None


def _read_progress(read_fd: int, on_frame, versions: list) -> None:
    with os.fdopen(read_fd) as stream:
        for line in stream:
            kind, _, value = line.strip().partition(" ")
            if kind == "frame":
                on_frame()
            elif kind == "version":
                versions.append(value)


# ---------------------------------------------------------------------------------------------
# Worker


def worker_sequences(sequences, index: int, count: int):
    """Worker k of K takes every K-th sequence of the shard: a partition that does not depend
    on what is already complete, so concurrent workers never overlap."""
    return sequences[index::count]


def run_worker(job: Job, progress_fd: int | None, make_scene) -> int:
    """Render the worker's part (its job's plan holds only its sequences)."""
    rows = job.plan.to_pylist()
    stream = os.fdopen(progress_fd, "w", buffering=1) if progress_fd is not None else None
    parent = os.getppid()

    def report(line: str) -> None:
        if stream:
            stream.write(line + "\n")

    render_rows(
        job.out,
        rows,
        make_scene,
        on_scene=lambda scene: report(f"version {scene.blender_version}"),
        on_frame=lambda row: report(f"frame {row['sample_id']}"),
        # An orphaned worker (its parent was killed) stops instead of racing a resumed run.
        should_stop=lambda: os.getppid() != parent,
    )
    if stream:
        stream.close()
    return 0


__all__ = ["ConfigError", "InputError", "Job", "OutputError", "prepare", "run", "run_worker"]

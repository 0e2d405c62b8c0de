"""Running the public commands as child processes: what `make demo` and `make reproduce` are
made of. Each step's output goes to its own log; a failure stops the caller with the log's
tail. The caller imports neither bpy nor torch, and never forks after importing them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from stereo_lightning.console import REPO
from stereo_lightning.errors import CHECKPOINT_NOT_DATA, InputError

PY = sys.executable


def run_config(checkpoint: Path) -> Path:
    """runs/<name>/<version>/checkpoints/x.ckpt → runs/<name>/<version>/config.yaml"""
    return Path(checkpoint).parent.parent / "config.yaml"


# What a checkpoint's pickle may name: torch's tensors and storages and plain containers, as
# torch's restricted unpickler reads them. The check here reads the names without torch (this
# process imports none) and without unpickling: the step that loads the file reads it again
# with that unpickler, which stays the guard.
_DATA_MODULES = ("torch", "collections", "_codecs")
_DATA_BUILTINS = ("set", "frozenset", "bytearray", "slice", "complex")
_STRING_PUSHES = ("SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE")


def _pickled_names(data: bytes) -> list[str]:
    """The ``module.name`` of every global a pickle imports; ``?`` where it cannot tell."""
    import pickletools

    names, recent = [], []
    for op, arg, _ in pickletools.genops(data):
        if op.name in ("GLOBAL", "INST"):
            names.append(str(arg).replace(" ", "."))
        elif op.name == "STACK_GLOBAL":  # module and name are the two strings pushed last
            pushed = recent[-2:]
            plain = len(pushed) == 2 and all(o == "str" for o, _ in pushed)
            names.append(".".join(str(a) for _, a in pushed) if plain else "?")
        if op.name not in ("MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT"):
            recent.append(("str" if op.name in _STRING_PUSHES else op.name, arg))
    return names


def _is_data(name: str) -> bool:
    module, _, attribute = name.rpartition(".")
    if module == "builtins":
        return attribute in _DATA_BUILTINS
    return module.partition(".")[0] in _DATA_MODULES


def check_checkpoint_is_data(checkpoint: Path) -> None:
    """A torch archive (a zip holding data.pkl) whose pickle names no code."""
    import zipfile

    try:
        with zipfile.ZipFile(checkpoint) as archive:
            pickles = [name for name in archive.namelist() if name.endswith("data.pkl")]
            data = archive.read(pickles[0]) if pickles else None
    except (zipfile.BadZipFile, OSError):
        data = None
    if data is None:
        raise InputError(f"--ckpts: {checkpoint}: not a PyTorch checkpoint (truncated or another "
                         "format)")  # fmt: skip
    try:
        names = _pickled_names(data)
    except ValueError:  # pickletools: a damaged pickle
        raise InputError(f"--ckpts: {checkpoint}: a damaged checkpoint (its pickle)") from None
    if not all(_is_data(name) for name in names):
        raise InputError(f"--ckpts: checkpoint {checkpoint} {CHECKPOINT_NOT_DATA}")


def check_run_checkpoints(checkpoints: list[Path]) -> None:
    """Each ``--ckpts`` file exists, lies in a run folder with its config.yaml, and holds data
    only: refused here in one line (an InputError), before any step runs, rather than as a
    failed step's log."""
    for checkpoint in checkpoints:
        if not checkpoint.is_file():
            raise InputError(f"--ckpts: {checkpoint} does not exist")
        if not run_config(checkpoint).is_file():
            raise InputError(
                f"--ckpts: {checkpoint} is not in a run folder with its config.yaml "
                f"(expected {run_config(checkpoint)})"
            )
        check_checkpoint_is_data(checkpoint)


def run_class_path(checkpoint: Path, section: str) -> str:
    """The class a checkpoint's run built for ``section`` ("model", "data"), from its
    config.yaml ("" where unset)."""
    import yaml

    config = yaml.safe_load(run_config(checkpoint).read_text()) or {}
    return (config.get(section) or {}).get("class_path", "")


def is_keypoint_run(checkpoint: Path) -> bool:
    """Whether the checkpoint's run trained the key-point task (its config.yaml says)."""
    return run_class_path(checkpoint, "model").endswith("KeypointTask")


def predictions_current(predictions: Path, checkpoint: Path) -> bool:
    """Whether a prediction file of ``checkpoint`` can be reused: it exists and, for a
    key-point model, was written by today's geometry (``keypoints.geometry.GEOMETRY_VERSION``);
    a file of an older geometry is predicted again."""
    if not predictions.exists():
        return False
    if not run_config(checkpoint).is_file() or not is_keypoint_run(checkpoint):
        return True
    import pyarrow.parquet as pq

    from stereo_lightning.keypoints.geometry import GEOMETRY_METADATA_KEY, GEOMETRY_VERSION

    metadata = pq.read_schema(predictions).metadata or {}
    return metadata.get(GEOMETRY_METADATA_KEY.encode()) == GEOMETRY_VERSION.encode()


def predict_command(
    checkpoint: Path, data: Path | None, split: str | None, output: Path, root_dir: Path,
    overwrite=False,
) -> list[str]:  # fmt: skip
    """The training CLI's ``predict`` of a checkpoint on one split of ``data``, through its
    run's own config.yaml (a model is always fed as it was trained), into ``output``. ``data``
    or ``split`` None: the run's own dataset, or its config's predict split."""
    from stereo_lightning.dataset import Dataset

    args = [PY, "-m", "stereo_lightning", "predict", "--config", str(run_config(checkpoint))]
    args += ["--ckpt_path", str(checkpoint)]
    if data is not None:
        args += ["--data.init_args.root", str(data)]
        args += ["--data.init_args.dataset_name", Dataset(data).name]
    args += [] if split is None else ["--data.init_args.predict_split", split]
    args += ["--prediction_writer.output", str(output)]
    args += ["--prediction_writer.overwrite", "true"] if overwrite else []
    args += ["--trainer.logger", "false", "--trainer.default_root_dir", str(root_dir)]
    return args


def fit_command(
    config: str | Path, data: Path, *, save_dir: Path, name: str, version: str | None = None,
    dataset_name: str | None = None, max_epochs: int | None = None, extra=(),
) -> list[str]:  # fmt: skip
    """The training CLI's ``fit`` of ``config`` on ``data``, into ``save_dir/name/version``."""
    args = [PY, "-m", "stereo_lightning", "fit", "--config", str(config)]
    args += ["--data.init_args.root", str(data)]
    if dataset_name is not None:
        args += ["--data.init_args.dataset_name", dataset_name]
    args += ["--trainer.logger.init_args.save_dir", str(save_dir)]
    args += ["--trainer.logger.init_args.name", name]
    if version is not None:
        args += ["--trainer.logger.init_args.version", version]
    if max_epochs is not None:
        args += ["--trainer.max_epochs", str(max_epochs)]
    return [*args, *map(str, extra)]


@dataclass(frozen=True)
class HybridStart:
    """Where SGBM + ICP starts as the hybrid: a learned predictions file, each estimate trusted
    within ``trust_sigma_m`` (None: the classical command's own rule); ``sparse_within_sigmas``:
    the opt-in rule for a fit flagged for its thin cloud alone (``classical
    --sparse-within-sigmas``; None: off)."""

    predictions: Path
    trust_sigma_m: float | None = None
    sparse_within_sigmas: float | None = None


def classical_command(
    data: Path, out: Path, *, split: str = "test", overwrite: bool = False,
    last_frames: bool = False, rig: str = "nominal", limit: int | None = None,
    start: HybridStart | None = None,
) -> list[str]:  # fmt: skip
    """SGBM + ICP over one split (``start``: the hybrid, from a learned file)."""
    args = [PY, "-m", "stereo_lightning.classical", "--data", str(data), "--split", split]
    args += ["--out", str(out), "--rig", rig]
    args += ["--overwrite"] if overwrite else []
    args += ["--last-frames"] if last_frames else []
    args += ["--limit", str(limit)] if limit is not None else []
    if start is not None:
        args += ["--start-from", str(start.predictions)]
        trust = start.trust_sigma_m
        args += ["--trust-sigma-m", repr(trust)] if trust is not None else []
        sparse = start.sparse_within_sigmas
        args += ["--sparse-within-sigmas", repr(sparse)] if sparse is not None else []
    return args


def evaluate_command(
    data: Path, out: Path, entries: list[tuple[str, Path]], split: str = "test", extra=()
) -> list[str]:
    """``evaluate`` of labelled prediction files on one split, into ``out`` (replaced)."""
    args = [PY, "-m", "stereo_lightning.evaluation", "--data", str(data), "--out", str(out)]
    args += ["--split", split, "--overwrite", "--predictions", *[str(p) for _, p in entries]]
    return [*args, "--labels", *[label for label, _ in entries], *extra]


class StepFailed(SystemExit):
    """A child command exited non-zero; the message holds the tail of its log."""


# A step quiet for this long says how far it is: its time so far and its log's last line
# (a progress bar with its ETA, where the command draws one).
HEARTBEAT_S = 60.0


def run_step(step: str, args: list[str], log: Path, program: str = "demo") -> float:
    """Run one command from the repository's root, its output into ``log``; returns seconds.
    Says where the log is as it starts, and every ``HEARTBEAT_S`` how far the step is."""
    log.parent.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    print(f"[{program}] {step} … (log: {_shown(log)})", flush=True)
    env = {**os.environ, "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "PASSIVE")}
    with log.open("a") as handle:
        handle.write(f"$ {' '.join(map(str, args))}\n")
        handle.flush()
        # A group of its own (a render's workers join it), so a stop reaches all of it.
        process = subprocess.Popen(args, cwd=REPO, stdout=handle, stderr=subprocess.STDOUT,
                                   env=env, start_new_session=True)  # fmt: skip
        try:
            with _terminate_raises():
                while True:
                    try:
                        returncode = process.wait(timeout=HEARTBEAT_S)
                        break
                    except subprocess.TimeoutExpired:
                        minutes = (time.perf_counter() - started) / 60
                        print(f"[{program}] {step}: {minutes:.0f} min so far; "
                              f"{latest_line(log)}", flush=True)  # fmt: skip
        except BaseException as stop:  # Ctrl-C or a kill -TERM of the caller: the child too
            interrupted = isinstance(stop, KeyboardInterrupt)
            _stop_group(process, signal.SIGINT if interrupted else signal.SIGTERM)
            raise
    seconds = time.perf_counter() - started
    if returncode != 0:
        tail = "\n".join(log.read_text().splitlines()[-15:])
        raise StepFailed(f"{program}: step '{step}' failed (exit {returncode}); {log}:\n{tail}")
    print(f"[{program}] {step}: {seconds:.0f} s", flush=True)
    return seconds


def reported(program: str, job: Callable[[], Path]) -> int:
    """A composed job's exit status: 1 with the failed step's message on stderr, else 0 with
    one line naming the report ``job`` returns."""
    try:
        report = job()
    except StepFailed as failed:
        print(failed, file=sys.stderr)
        return 1
    print(f"[{program}] report: {report}")
    return 0


def emit_records(bench_out: Path | None, records: Callable[[], list[dict]]) -> None:
    """Merge a job's benchmark records (made only then) into ``--bench-out`` where given."""
    if bench_out:
        from stereo_lightning.machine.benchrecord import emit

        emit(records(), bench_out)


def job_done(program: str, started: float, report: Path, bench_out: Path | None = None,
             records: Callable[[], list[dict]] = list) -> int:  # fmt: skip
    """The end of a long job: its records into ``--bench-out``, then its time and report."""
    emit_records(bench_out, records)
    minutes = (time.perf_counter() - started) / 60
    print(f"[{program}] done in {minutes:.1f} min; report: {report}")
    return 0


# How long a stopped step has to end (a render finishes its frame, a fit its checkpoint write)
# before its group is killed.
STOP_GRACE_S = 30.0


@contextmanager
def _terminate_raises() -> Iterator[None]:
    """SIGTERM ends this process by raising SystemExit (exit 143) rather than at once, so the
    step's child is stopped first instead of left running with PPID 1."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _stop_group(process: subprocess.Popen, how: int) -> None:
    """Pass the stop on to the child's process group and wait for it; killed past the grace."""
    try:
        os.killpg(process.pid, how)
        process.wait(timeout=STOP_GRACE_S)
    except ProcessLookupError:
        pass
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def latest_line(log: Path, width: int = 140) -> str:
    """The last thing a log says: its final line, or a progress bar's latest redraw."""
    with log.open("rb") as handle:
        handle.seek(max(0, log.stat().st_size - 8192))
        text = handle.read().decode("utf-8", errors="replace")
    parts = [part.strip() for part in text.replace("\r", "\n").split("\n") if part.strip()]
    last = parts[-1] if parts else "(nothing logged yet)"
    return last if len(last) <= width else last[: width - 1] + "…"


def _shown(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def newest(pattern: str, root: Path) -> Path:
    found = sorted(Path(root).glob(pattern), key=lambda p: p.stat().st_mtime)
    if not found:
        raise SystemExit(f"nothing matches {root}/{pattern}")
    return found[-1]


def render_args(config: str, out: Path, workers: int, extra: list[str] = ()) -> list[str]:
    """The render command; continues the dataset when ``out`` already holds one (the
    renderer refuses a folder holding another dataset)."""
    args = [PY, "blender/render_sequences.py", "--config", config, "--out", str(out)]
    args += ["--workers", str(workers), *extra]
    if (Path(out) / "dataset.json").exists():
        args.append("--resume")
    return args

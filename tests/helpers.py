"""What many tests share: the repository root and a fresh Python process to run code in."""

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_python(code_or_args, timeout=300, **kwargs):
    """Run Python in a fresh process: bpy is never imported into the test process itself,
    because a process that imported bpy must not fork (DataLoader workers do)."""
    args = ["-c", code_or_args] if isinstance(code_or_args, str) else list(code_or_args)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=REPO,
        **kwargs,
    )


class _Payload:
    """Unpickled in full, this creates ``marker``: the proof that a loader ran a file's code."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch '{self.marker}'",))


def pickle_payload(marker: Path) -> bytes:
    import pickle

    return pickle.dumps({"kind": "stereo_lightning.svr/2", "pipeline": _Payload(marker)})


def tiny_fit_args(data, runs, epochs: int | None = 1, subcommand: str = "fit") -> list[str]:
    """The training CLI's ``subcommand`` for the tiny CNN on a fake 64×36 pair set at ``data``,
    for ``epochs`` (None: the trainer's default), its run folder under ``runs``."""
    args = [subcommand, "--model", "stereo_lightning.tasks.PositionRegressionTask",
            "--model.init_args.arch", "tiny", "--model.init_args.input_size", "[64, 36]",
            "--data", "stereo_lightning.data.datamodules.StereoPairDataModule",
            "--data.init_args.root", str(data)]  # fmt: skip
    if epochs is not None:
        args += ["--trainer.max_epochs", str(epochs)]
    return [*args, "--trainer.logger.init_args.save_dir", str(runs)]


def payload_checkpoint(path: Path, marker: Path, state_dict: dict | None = None) -> Path:
    """A torch checkpoint (a real zip archive with data.pkl) whose pickle runs a command:
    ``state_dict`` (e.g. a real network's) makes it pass every check short of unpickling."""
    import torch

    torch.save({"state_dict": state_dict or {}, "hyper_parameters": _Payload(marker)}, path)
    return path


def miscalibrated_copy(clean, out, yaw_deg: float = 0.4):
    """The clean fake set under another name, its card and manifest saying that its right
    camera was turned by ``yaw_deg`` (the pixels are the clean ones)."""
    import json
    import shutil

    import pyarrow as pa

    from stereo_lightning.dataset.manifest import read_manifest, schema_for
    from stereo_lightning.testing import write_card_only, write_manifest

    shutil.copytree(clean, out, ignore=shutil.ignore_patterns("cache"))
    card = json.loads((out / "dataset.json").read_text())
    card["calibration_error"] = {"enabled": yaw_deg != 0}
    card["name"] = card["config"]["name"] = out.name
    write_card_only(out, card)
    table = read_manifest(out)
    index = table.schema.get_field_index("right_yaw_error_deg")
    table = table.set_column(
        index, "right_yaw_error_deg", pa.array([yaw_deg] * table.num_rows, pa.float64())
    )
    write_manifest(out, table.cast(schema_for(card["name"])))
    return out


def load_script(relative: str):
    """A script under the repository (``scripts/x.py``) as a module, registered in sys.modules
    under its stem (dataclasses look their module up there)."""
    import importlib.util

    path = REPO / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def until(attempt, timeout_s: float = 5.0):
    """``attempt()``'s first truthy answer, retried for up to ``timeout_s``: a killed process's
    kernel lock is dropped a few milliseconds after it dies (the kernel closes an exiting
    task's files on a deferred work queue), not at the instant ``kill`` returns."""
    import time

    deadline = time.monotonic() + timeout_s
    while not (found := attempt()):
        assert time.monotonic() < deadline, f"{attempt} never succeeded in {timeout_s} s"
        time.sleep(0.01)
    return found


def wait_until_zombie(pid: int) -> None:
    """Until ``pid`` has died but is not yet reaped (a SIGKILL is delivered asynchronously)."""
    until(lambda: Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z")

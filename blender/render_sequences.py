"""Render a dataset of stereo pairs from a config (configs/render/*.yaml).

Either with the bpy module:
    .venv/bin/python blender/render_sequences.py --config C --out D [options]
or inside a Blender executable (its Python needs numpy, pyyaml, pyarrow, tqdm: put what it
lacks into .blender-deps/ with `make blender-deps BLENDER=/path/to/blender`):
    blender -b --factory-startup --python-exit-code 1 -P blender/render_sequences.py -- \
        --config C --out D [options]

Every frame is decided by the plan (config + seed) before rendering, so the manifest rows and
the image bytes do not depend on --workers or --shard, and a killed run continued with --resume
renders only what is missing. Bad input prints one line on stderr and exits 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# The repo root for `stereo_lightning` and `blender.*`; .blender-deps (`make blender-deps`) for
# what Blender's own Python lacks, appended so that an interpreter's own packages win. Done
# before any project import, since Blender does not put the script's folder on sys.path.
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
if str(REPO / ".blender-deps") not in sys.path:
    sys.path.append(str(REPO / ".blender-deps"))

from stereo_lightning.errors import EXIT_INPUT_ERROR as EXIT_INPUT  # noqa: E402 (stdlib only)
from stereo_lightning.errors import OneLineParser  # noqa: E402

# "stereo-lightning render" when run through the console command (stereo_lightning.console).
PROGRAM = os.environ.get("STEREO_LIGHTNING_PROG") or "render_sequences"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROGRAM, description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", required=True, help="render config YAML")
    parser.add_argument("--out", required=True, help="dataset folder to write")
    parser.add_argument("--count", type=int, help="override the config's count")
    parser.add_argument("--seed", type=int, help="override the config's seed (0 is a seed)")
    parser.add_argument("--resolution", metavar="WxH", help="override camera.resolution")
    parser.add_argument("--engine", help="override render.engine (workbench | cycles)")
    parser.add_argument("--shard", metavar="I/N", help="render only shard I of N (by sequence)")
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="K",
        help="render in K child processes (default 1: in this process)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue a dataset already in --out; complete frames are kept",
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)  # set by the parent: k/K
    # The parent's config, overrides and drawn seed applied, as JSON: a worker renders exactly
    # what its parent checked and planned, without re-reading and re-resolving the YAML.
    parser.add_argument("--resolved-config", help=argparse.SUPPRESS)
    parser.add_argument("--progress-fd", type=int, help=argparse.SUPPRESS)
    return parser


def script_arguments(argv: list[str]) -> list[str]:
    """Under Blender the script's own arguments follow '--'."""
    return argv[argv.index("--") + 1 :] if "--" in argv else argv[1:]


def missing_module_message(name: str) -> str:
    """One line for an interpreter without the project's packages (a Blender executable's own
    Python before `make blender-deps`)."""
    bpy = sys.modules.get("bpy")
    binary = getattr(getattr(bpy, "app", None), "binary_path", "") if bpy else ""
    if binary:
        fix = f"make blender-deps BLENDER={binary}"
    else:
        fix = "make setup, then run it with .venv/bin/python"
    return f"{PROGRAM}: this Python ({sys.executable}) has no module {name!r}; run `{fix}`"


def main(argv: list[str] | None = None, make_scene=None) -> int:
    """``make_scene`` (a config -> scene factory) replaces the Blender scene in tests."""
    argv = sys.argv if argv is None else argv
    args = build_parser().parse_args(script_arguments(argv))

    try:
        from blender import render_job
        from stereo_lightning.errors import unwritable, write_error_line
        from stereo_lightning.studio.config import ConfigError
    except ModuleNotFoundError as error:
        print(missing_module_message(error.name), file=sys.stderr)
        return EXIT_INPUT

    from tqdm import tqdm

    def progress(**kwargs):
        kwargs = {"unit": "frame", **kwargs}
        return tqdm(file=sys.stderr, mininterval=0.5, dynamic_ncols=True, **kwargs)

    worker = None
    try:
        if args.worker:
            worker = render_job.parse_fraction(args.worker, "--worker")
        job = render_job.prepare(
            args, command=list(argv), worker=worker, progress=None if worker else progress
        )
    except (ConfigError, render_job.InputError) as error:  # an OutputError is one too
        print(f"{PROGRAM}: {error}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as error:  # a full, read-only or blocked --out: the user's to fix
        if unwritable(error) is None:
            raise
        print(f"{PROGRAM}: {write_error_line(unwritable(error))}", file=sys.stderr)
        return EXIT_INPUT
    factory = (make_scene or render_job.real_scene_factory)(job.config)
    if worker is not None:
        try:
            return render_job.run_worker(job, args.progress_fd, factory)
        except render_job.OutputError as error:  # its last line is what the parent reports
            print(f"{PROGRAM}: {error}", file=sys.stderr)
            return 1
    try:
        code = render_job.run(job, factory, progress)
        if code == 0:
            frames = job.plan.num_rows
            print(f"{PROGRAM}: {frames} frames and their manifest in {job.out}", file=sys.stderr)
        return code
    except render_job.OutputError as error:  # full or read-only --out: the user's to fix
        print(f"{PROGRAM}: {error}; what was written is kept (--resume goes on)", file=sys.stderr)
        return EXIT_INPUT
    except render_job.InputError as error:  # another render holds the folder
        print(f"{PROGRAM}: {error}", file=sys.stderr)
        return EXIT_INPUT
    except RuntimeError as error:
        print(f"{PROGRAM}: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

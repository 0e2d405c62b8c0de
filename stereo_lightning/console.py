"""``stereo-lightning``: one console command for every job, installed by ``make setup`` (or
``pip install .``, which runs from any folder: see stereo_lightning/project_files.py).

    stereo-lightning render --config configs/render/cnn-12-20-bg-small.yaml --out datasets/x
    stereo-lightning fit --config configs/train/model/yolo.yaml \
        --data.init_args.root datasets/cnn-12-20-bg
    stereo-lightning evaluate --data datasets/x --out reports/x --predictions p.parquet
    stereo-lightning reproduce --scale small

Each subcommand is the module that does the job, imported only when it is asked for, so
``render`` never imports torch and ``--help`` of one job costs nothing of the others. The
modules still run on their own (``python -m stereo_lightning.classical``, ``blender -b -P
blender/render_sequences.py -- …``); through this command their help and errors name
``stereo-lightning <job>``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from stereo_lightning import project_files

NAME = "stereo-lightning"
PROG_ENV = "STEREO_LIGHTNING_PROG"  # how a job's parser names itself when run from here
REPO = project_files.ROOT  # the checkout's root, or where a wheel put the project's files

# job: (module, what it does). fit/validate/test/predict share the training CLI.
JOBS = {
    "render": ("blender.render_sequences", "render a dataset from a render config (bpy)"),
    "degrade": ("stereo_lightning.studio.degrade", "a degraded copy of a clean dataset"),
    "preview": ("stereo_lightning.studio.preview", "contact sheet and histograms of a dataset"),
    "fit": ("stereo_lightning.tasks.cli", "train a network (LightningCLI)"),
    "validate": ("stereo_lightning.tasks.cli", "validate a checkpoint"),
    "test": ("stereo_lightning.tasks.cli", "test a checkpoint on the test split"),
    "predict": ("stereo_lightning.tasks.cli", "write a checkpoint's predictions to Parquet"),
    "svr": ("stereo_lightning.svr.cli", "the SVR baseline: fit | predict"),
    "classical": ("stereo_lightning.classical.cli", "SGBM + ICP over a dataset split"),
    "estimate": ("stereo_lightning.estimator.cli", "the shipped estimator on a pair or a split"),
    "evaluate": ("stereo_lightning.evaluation.cli", "score prediction files: report + plots"),
    "compare": ("stereo_lightning.pipelines.compare", "checkpoints + SGBM + ICP on a split"),
    "ensemble": ("stereo_lightning.evaluation.ensemble", "seeded models' files -> mean + sigma"),
    "track": ("stereo_lightning.tracking.cli", "track per-frame estimates of sequences"),
    "stream": ("stereo_lightning.inference.stream_predict", "stream a CNN-LSTM over sequences"),
    "export": ("stereo_lightning.inference.export", "export a checkpoint to ONNX"),
    "reproduce": ("stereo_lightning.pipelines.reproduce", "the CPU reproduction (make reproduce)"),
    "robustness": ("stereo_lightning.pipelines.robustness", "error against degradation level"),
    "demo": (
        "stereo_lightning.pipelines.demo",
        "the whole pipeline on a small default (make demo)",
    ),
}
TRAINING = ("fit", "validate", "test", "predict")
# Jobs that run their steps from the checkout's root and write datasets/, runs/ and reports/
# inside it: an installed wheel has none to run in.
CHECKOUT_ONLY = ("compare", "reproduce", "robustness", "demo")


def program(default: str) -> str:
    """The name a job's parser shows: ``stereo-lightning <job>`` when run from here."""
    return os.environ.get(PROG_ENV) or default


def job_parser(module: str, doc: str | None) -> argparse.ArgumentParser:
    """A job's argument parser, named as the console runs it (``program``) and described by
    the first line of its module's docstring."""
    description = doc.splitlines()[0] if doc else None
    return argparse.ArgumentParser(prog=program(f"python -m {module}"), description=description)


def usage() -> str:
    width = max(map(len, JOBS))
    lines = [f"usage: {NAME} <job> [options]   ({NAME} <job> --help for a job's options)", ""]
    lines += [f"  {job:<{width}}  {what}" for job, (_, what) in JOBS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    job, rest = argv[0], argv[1:]
    if job not in JOBS:
        print(f"{NAME}: unknown job {job!r}; one of {', '.join(JOBS)}", file=sys.stderr)
        return 2
    if job in CHECKOUT_ONLY and not project_files.IN_CHECKOUT:
        print(f"{NAME} {job}: runs only from a checkout of the project (make {job})",
              file=sys.stderr)  # fmt: skip
        return 2
    os.environ[PROG_ENV] = f"{NAME} {job}"
    if project_files.IN_CHECKOUT and str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))  # a checkout's `blender` package lives beside the package
    rest = project_files.with_project_configs(rest)
    module = importlib.import_module(JOBS[job][0])
    if job in TRAINING:
        sys.argv = [NAME]  # LightningCLI names itself after argv[0]; its args come from here
        module.main([job, *rest])
        return 0
    if job == "render":
        return module.main([f"{NAME} render", *rest])
    result = module.main(rest)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())

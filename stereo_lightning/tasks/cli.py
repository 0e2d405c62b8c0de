"""The training command line: ``python -m stereo_lightning fit|validate|test|predict -c x.yaml``.

A LightningCLI over every task and DataModule (subclass mode: each YAML names its classes by
class_path), with the thesis's defaults: at most 100 epochs, early stopping after 20 epochs
without a better val_rmse, the best val_rmse checkpoint kept, TensorBoard logs under runs/,
and the full config saved into each run's folder. Bad input (an unknown key, a bad value, bad
data, a checkpoint of another architecture, an output that exists) ends with one line on stderr
and exit status 2.
"""

from __future__ import annotations

import importlib
import pickle
import re
import sys
import threading
import warnings
from pathlib import Path

import yaml
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI, SaveConfigCallback

from stereo_lightning.data.cache import DataError
from stereo_lightning.data.datamodules import BaseDataModule
from stereo_lightning.dataset.lock import FolderLock, LockHeld
from stereo_lightning.errors import (
    CHECKPOINT_NOT_DATA,
    InputError,
    check_writable_folder,
    unwritable,
    write_error_line,
)
from stereo_lightning.machine.hardware import default_trainer_precision
from stereo_lightning.models.errors import ModelError
from stereo_lightning.models.registry import load_checkpoint_file
from stereo_lightning.output_guard import refuse_destructive_output
from stereo_lightning.tasks.base import BaseTask
from stereo_lightning.tasks.callbacks import (
    OUTPUT_OPTION,
    AtomicModelCheckpoint,
    EpochEarlyStopping,
    PredictionWriter,
)
from stereo_lightning.tasks.tag_units import metrics_table
from stereo_lightning.tasks.trusted_config import (
    TRUSTED_MODE,
    UntrustedConfig,
    check_config_files,
)

# On a machine with Slurm installed Lightning warns at every fit run outside a job that srun
# "is available but not used": a fit on a login node or a workstation is not a mistake, and
# under srun (scripts/slurm/fit-ddp.sbatch) it is silent anyway.
warnings.filterwarnings("ignore", message=r"The `srun` command is available on your system")

RUNS_DIR = "runs"
TRAINER_DEFAULTS = {
    "max_epochs": 100,
    "log_every_n_steps": 10,
    "logger": {
        "class_path": "lightning.pytorch.loggers.TensorBoardLogger",
        # No −1 placeholder for hp_metric at the start of every fit, test or predict: the fit
        # writes the best val_rmse at its end (BaseTask.on_train_end), and a later `test` in
        # the run's folder must not cover it in TensorBoard's HPARAMS view.
        # No name: the run is named after its model and its data (_name_the_run).
        "init_args": {"save_dir": RUNS_DIR, "name": None, "default_hp_metric": False},
    },
}


class CLIInputError(Exception):
    """The command line or a config file is wrong (raised instead of argparse's exit)."""


class RunFolderTaken(Exception):
    """A run folder already holds the config of another run."""


class OneLineErrorParser(LightningArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)  # "--trainer.max_epoch" must not pass
        kwargs.setdefault("parser_mode", TRUSTED_MODE)  # every value loaded is checked first
        super().__init__(*args, **kwargs)

    def error(self, message: str, ex: Exception | None = None):
        raise CLIInputError(message) from ex


FIT_LOCK = ".fit.lock"


class GuardedSaveConfig(SaveConfigCallback):
    """Saves the full config into the run folder, but never over another run's config: a
    folder (e.g. an explicit logger version) holding a different config is refused. The same
    config again (a resumed run) is fine, and so is one that differs only in
    ``trainer.max_epochs`` (a run continued for more epochs) or in the linked
    ``data.init_args.size``, or whose data root and run folder are spelled by another path to
    the same folder (a second checkout whose ``datasets`` and ``runs`` link to the same
    store). A folder whose run never finished an epoch (it died in its sanity check: a
    config.yaml and no checkpoint) holds nothing to protect, and is reused by the corrected
    retry."""

    IGNORED = ("ckpt_path",)
    IGNORED_TRAINER = ("max_epochs",)

    def setup(self, trainer, pl_module, stage: str) -> None:
        if stage != "fit" and not self.already_saved and self.save_to_log_dir:
            # validate/test/predict of a trained run read its folder, never rewrite its
            # config: skip where one is there already or where no logger gives a folder
            # (predicting with --trainer.logger false must not drop config.yaml in the cwd).
            log_dir = trainer.log_dir  # collective: every rank asks
            existing = Path(log_dir or ".") / self.config_filename
            if trainer.logger is None or existing.is_file():
                self.already_saved = True
        if not self.already_saved and self.save_to_log_dir:
            log_dir = trainer.log_dir  # collective: every rank asks
            existing = Path(log_dir or ".") / self.config_filename
            if trainer.is_global_zero and existing.is_file():
                old = self._comparable(yaml.safe_load(existing.read_text()))
                new = self._comparable(yaml.safe_load(self.parser.dump(self.config)))
                if old != new and _trained_in(existing.parent):
                    raise RunFolderTaken(
                        f"{existing.parent} already holds a run of another config; "
                        "choose another --trainer.logger.init_args.version or name"
                    )
        super().setup(trainer, pl_module, stage)

    def _comparable(self, config) -> dict:
        config = _without_nulls(dict(config or {}))
        for key in self.IGNORED:
            config.pop(key, None)
        trainer = dict(config.get("trainer") or {})
        for key in self.IGNORED_TRAINER:
            trainer.pop(key, None)
        config["trainer"] = trainer
        data = dict(config.get("data") or {})
        # Linked from model.init_args.input_size; runs saved before the link wrote it out.
        data["init_args"] = {k: v for k, v in (data.get("init_args") or {}).items() if k != "size"}
        if "root" in data["init_args"]:
            data["init_args"]["root"] = _resolved(data["init_args"]["root"])
        config["data"] = data
        logger = trainer.get("logger")
        arguments = logger.get("init_args") if isinstance(logger, dict) else None
        if isinstance(arguments, dict) and "save_dir" in arguments:
            trainer["logger"] = {**logger, "init_args": {
                **arguments, "save_dir": _resolved(arguments["save_dir"])}}  # fmt: skip
        return config


def _trained_in(run_dir: Path) -> bool:
    """Whether a run folder holds a checkpoint: every finished epoch writes last.ckpt."""
    return next(Path(run_dir).rglob("*.ckpt"), None) is not None


def _resolved(path) -> str:
    """A path as the folder it reaches (links followed), for comparing two spellings."""
    return str(Path(path).resolve()) if isinstance(path, str) else path


def _without_nulls(value):
    """A config with its null entries dropped: the saved YAML spells out defaults that are
    null, a fresh dump of the same config may leave them out."""
    if isinstance(value, dict):
        return {k: _without_nulls(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_without_nulls(v) for v in value]
    return value


class StereoCLI(LightningCLI):
    def after_fit(self) -> None:
        """Say where the run went: its folder and its best checkpoint."""
        trainer = self.trainer
        # Collective (a broadcast under DDP): every rank asks, or rank 0 waits for a rank
        # that has already left, and the fit ends in a gloo error after it finished.
        log_dir = trainer.log_dir
        if trainer.is_global_zero and log_dir and not trainer.fast_dev_run:
            best = getattr(trainer.checkpoint_callback, "best_model_path", "") or "none"
            print(f"run folder: {log_dir}; best checkpoint: {best}", file=sys.stderr)
        lock = getattr(self, "_run_lock", None)
        if lock is not None:
            lock.release()

    def before_instantiate_classes(self) -> None:
        # No precision given: bf16 where the CPU computes it natively (AMX / AVX512-BF16),
        # fp32 elsewhere. Written into the config, so every run's saved config.yaml says
        # which one it trained with; `--trainer.precision 32-true` is fp32 anywhere.
        config = self.config[self.subcommand] if self.subcommand else self.config
        if config.get("trainer") is not None and config["trainer"].get("precision") is None:
            config["trainer"]["precision"] = default_precision_for(config["trainer"])
        _name_the_run(config)
        if self.subcommand in ("validate", "test", "predict"):
            _log_into_the_run_of_its_config(config)
        if self.subcommand == "predict":
            _check_prediction_output(config)

    def _parse_ckpt_path(self) -> None:
        """LightningCLI would overwrite the config's model arguments with those stored in the
        checkpoint, silently turning a "yolo" config into whatever the checkpoint holds. The
        model is always the config's; BaseTask.on_load_checkpoint refuses a checkpoint of
        another architecture with one line. What happens here instead: a named checkpoint
        file must be a whole one, holding data only. Lightning calls this right after parsing,
        before the seed, the Trainer and their log lines, so a missing, truncated, foreign or
        code-carrying file is refused in one line before anything else is said or done."""
        subcommand = self.config.get("subcommand")
        config = self.config[subcommand] if subcommand else self.config
        path = config.get("ckpt_path")
        if path is None or str(path) in ("last", "best", "hpc", "registry"):
            return
        check_checkpoint_file(Path(path))

    def before_fit(self) -> None:
        self._check_last_checkpoint()
        self._take_run_folder()

    def _check_last_checkpoint(self) -> None:
        """``--ckpt_path last`` is resolved by Lightning once the fit has begun (its data set
        up, its summary said): the file it will resume from is checked here instead, as a
        named one is, before anything is said."""
        subcommand = self.config.get("subcommand")
        config = self.config[subcommand] if subcommand else self.config
        if str(config.get("ckpt_path")) != "last" or self.trainer.checkpoint_callback is None:
            return
        log_dir = self.trainer.log_dir  # collective: every rank asks
        folder = self.trainer.checkpoint_callback.dirpath or Path(log_dir or ".") / "checkpoints"
        last = Path(folder) / f"{AtomicModelCheckpoint.CHECKPOINT_NAME_LAST}.ckpt"
        if last.is_file():
            check_checkpoint_file(last)

    def _take_run_folder(self) -> None:
        """One fit per run folder, as one render per dataset shard: a second fit into the
        same fixed version while the first runs is refused, naming the first's process,
        before it writes anything there. A killed fit's lock is stale and taken over."""
        run_dir = self.trainer.log_dir  # collective: every rank asks
        if not self.trainer.is_global_zero or not run_dir or self.trainer.fast_dev_run:
            return
        self._run_lock = FolderLock(Path(run_dir) / FIT_LOCK, "trained")
        try:
            self._run_lock.acquire()
        except LockHeld as error:
            raise RunFolderTaken(str(error)) from None

    def _prepare_subcommand_kwargs(self, subcommand: str) -> dict:
        """Lightning loads ``--ckpt_path`` with the unpickler ``weights_only`` picks: always the
        restricted one, whatever the command line says (a checkpoint is data)."""
        kwargs = super()._prepare_subcommand_kwargs(subcommand)
        if kwargs.get("weights_only") is False:
            raise CLIInputError(
                "--weights_only false is refused: checkpoints are loaded as data, never as code"
            )
        if "weights_only" in self._subcommand_method_arguments[subcommand]:
            kwargs["weights_only"] = True
        if subcommand in ("validate", "test"):
            kwargs["verbose"] = False  # Lightning's table has no units: after_test prints ours
        return kwargs

    def after_test(self) -> None:
        self._print_metrics("test")

    def after_validate(self) -> None:
        self._print_metrics("val")

    def _print_metrics(self, stage: str) -> None:
        if not self.trainer.is_global_zero:
            return
        metrics = {
            tag: float(value)
            for tag, value in sorted(self.trainer.callback_metrics.items())
            if tag.startswith(f"{stage}_") and getattr(value, "numel", lambda: 1)() == 1
        }
        if metrics:
            print(f"{stage} metrics:\n{metrics_table(metrics)}")

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        parser.add_lightning_class_args(EpochEarlyStopping, "early_stopping")
        parser.add_lightning_class_args(AtomicModelCheckpoint, "checkpoint")
        parser.add_lightning_class_args(PredictionWriter, "prediction_writer")
        # The image size is the model's, stated once: the DataModule resizes to it.
        parser.link_arguments("model.init_args.input_size", "data.init_args.size", apply_on="parse")
        parser.set_defaults(
            {
                "early_stopping.monitor": BaseTask.monitor,
                "early_stopping.mode": BaseTask.mode,
                "early_stopping.patience_epochs": 20,
                "checkpoint.monitor": BaseTask.monitor,
                "checkpoint.mode": BaseTask.mode,
                # underscores only: a "/" or "=" in a file name makes trouble
                "checkpoint.filename": "best_epoch{epoch:03d}_val_rmse{val_rmse:.4f}",
                "checkpoint.auto_insert_metric_name": False,
                "checkpoint.save_last": True,
            }
        )


def check_checkpoint_file(path: Path) -> None:
    """torch writes checkpoints as zip archives holding ``<name>/data.pkl``; a file that is
    not one (cut short, garbage, another format) cannot be loaded."""
    import zipfile

    if not path.is_file():
        raise CLIInputError(f"--ckpt_path {path}: no such file")
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError):
        raise CLIInputError(
            f"--ckpt_path {path}: not a PyTorch checkpoint (truncated or another format)"
        ) from None
    if not any(name.endswith("data.pkl") for name in names):
        raise CLIInputError(f"--ckpt_path {path}: a zip archive, but not a PyTorch checkpoint")
    try:  # the restricted unpickler, tensors left on disk: refuses a pickle that names code
        load_checkpoint_file(path, mmap=True)
    except ModelError as error:
        raise CLIInputError(f"--ckpt_path: {error}") from None


def _name_the_run(config) -> None:
    """A run its config and command line leave unnamed is named after what it trains and the
    data it trains on, ``<model>-<dataset folder>`` (``yolo-cnn-12-20-bg``): a recipe composed
    with any dataset (``--config model/yolo.yaml --config data/….yaml``, or a root of one's
    own) lands in a folder of its own, never under another dataset's name."""
    logger = (config.get("trainer") or {}).get("logger")
    if not hasattr(logger, "get") or logger.get("init_args") is None:
        return
    model, data = config.get("model"), config.get("data")
    if logger["init_args"].get("name") is not None or model is None or data is None:
        return
    root = (data.get("init_args") or {}).get("root")
    if root is None:
        return
    module, _, name = str(model["class_path"]).rpartition(".")
    task = getattr(importlib.import_module(module), name)
    prefix = task.run_name_prefix(model["init_args"])
    logger["init_args"]["name"] = f"{prefix}-{Path(str(root)).name}"


def _check_prediction_output(config) -> None:
    """A named predictions file must not be an input of the command (its checkpoint, its
    configs, its dataset) and its folder must take a file: refused before the Trainer starts
    and says its banner. PredictionWriter checks the default path (the run's folder) again
    once the Trainer names it."""
    output = (config.get("prediction_writer") or {}).get("output")
    if output is None:
        return
    root = ((config.get("data") or {}).get("init_args") or {}).get("root")
    configs = [str(path) for path in config.get("config") or []]
    inputs = [config.get("ckpt_path"), root, *configs]
    refuse_destructive_output(output, inputs, what=OUTPUT_OPTION)
    check_writable_folder(Path(output).parent, OUTPUT_OPTION)


def _log_into_the_run_of_its_config(config) -> None:
    """``test --config runs/<name>/version_0/config.yaml``: the fit saved its config with the
    logger's version unset (the next free one), which would open version_1 beside the run.
    A config read from inside a run folder of its own logger names that run instead."""
    logger = (config.get("trainer") or {}).get("logger")
    files = config.get("config") or []
    if not files or not hasattr(logger, "get") or logger.get("init_args") is None:
        return
    init = logger["init_args"]
    if init.get("version") is not None or init.get("save_dir") is None:
        return
    run_dir = Path(str(files[-1])).resolve().parent
    name = init.get("name") or ""
    if (run_dir / "checkpoints").is_dir() and run_dir.parent == (
        Path(str(init["save_dir"])) / name
    ).resolve():
        init["version"] = run_dir.name


def default_precision_for(trainer: dict) -> str:
    """The default precision for the accelerator the trainer will use."""
    import torch

    accelerator = str(trainer.get("accelerator") or "auto")
    if accelerator in ("gpu", "cuda") or (accelerator == "auto" and torch.cuda.is_available()):
        return "bf16-mixed" if torch.cuda.is_bf16_supported() else "16-mixed"
    return default_trainer_precision()


def build_cli(
    args: list[str] | None = None, run: bool = True, cli_class: type[StereoCLI] = StereoCLI
) -> StereoCLI:
    return cli_class(
        BaseTask,
        BaseDataModule,
        subclass_mode_model=True,
        subclass_mode_data=True,
        seed_everything_default=0,
        trainer_defaults=TRAINER_DEFAULTS,
        save_config_callback=GuardedSaveConfig,
        save_config_kwargs={"overwrite": True},
        parser_class=OneLineErrorParser,
        load_from_checkpoint_support=False,  # see StereoCLI._parse_ckpt_path
        args=args,
        run=run,
    )


# pickle.UnpicklingError: a checkpoint Lightning resolves itself (--ckpt_path last, best) is
# read with the restricted unpickler too, but after _parse_ckpt_path could check it.
INPUT_ERRORS = (
    CLIInputError, RunFolderTaken, DataError, ModelError, FileExistsError, InputError,
    UntrustedConfig, pickle.UnpicklingError,
)  # fmt: skip


def one_line(error: BaseException) -> str:
    if isinstance(error, pickle.UnpicklingError):  # torch's explanation runs to many lines
        return f"--ckpt_path: the checkpoint {CHECKPOINT_NOT_DATA}"
    text = re.sub(r"\s+", " ", str(error)).strip()
    # jsonargparse explains a bad subclass value by trying every Union member; the first
    # member's complaint is the one that matters ("Option 'x' is not accepted").
    match = re.match(r'(Parser key "[^"]+"): Does not validate .*? Errors: - (.*?)(?: - |$)', text)
    if match:
        text = f"{match[1]}: {match[2]}"
    return text or type(error).__name__


def input_error(error: BaseException) -> BaseException | None:
    """The input error behind `error`, if any: jsonargparse re-raises an exception from a
    class's __init__ as a ValueError listing every Union member it tried."""
    while error is not None:
        if isinstance(error, INPUT_ERRORS):
            return error
        error = error.__cause__ or error.__context__
    return None


class ThreadWriteErrors:
    """While active, a write error in another thread (TensorBoard's event writer on a full
    disk) is kept instead of printed as that thread's traceback: the command ends with the
    one line of the rule, whichever thread met the full disk first."""

    def __init__(self):
        self.found: list[OSError] = []

    def __enter__(self) -> ThreadWriteErrors:
        self._previous = threading.excepthook

        def hook(args) -> None:
            error = unwritable(args.exc_value)
            if error is None:
                self._previous(args)
            else:
                self.found.append(error)

        threading.excepthook = hook
        return self

    def __exit__(self, *exc) -> None:
        threading.excepthook = self._previous


def main(args: list[str] | None = None) -> StereoCLI:
    """Run the CLI; bad input and unwritable outputs exit with status 2 after one line on
    stderr."""
    with ThreadWriteErrors() as threads:
        try:
            check_config_files(sys.argv[1:] if args is None else args)
            cli = build_cli(args)
        except Exception as error:
            cause = input_error(error)
            if cause is None:
                write_error = unwritable(error) or (threads.found[0] if threads.found else None)
                if write_error is None:
                    raise
                print(f"error: {write_error_line(write_error)}", file=sys.stderr)
                raise SystemExit(2) from None
            print(f"error: {one_line(cause)}", file=sys.stderr)
            raise SystemExit(2) from None
    if threads.found:  # only the logger's thread failed: the run's logs are incomplete
        print(f"error: {write_error_line(threads.found[0])} (the TensorBoard log)", file=sys.stderr)
        raise SystemExit(2)
    return cli

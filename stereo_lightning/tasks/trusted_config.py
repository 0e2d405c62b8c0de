"""What a training config may name: the project's, Lightning's and torch's classes only.

jsonargparse imports whatever a ``class_path`` names, and a value of a ``Callable`` parameter
too: a config with ``LambdaCallback`` and ``on_fit_start: os.system`` had its command called.
A config is data, so every value jsonargparse loads (each ``--config`` file and each value on
the command line) comes through ``trusted_yaml_load`` first, the parser's loader (see
``OneLineErrorParser``): the one bounded reader's rules (no alias, no duplicate key, a size
limit), then a refusal of any name outside ``ALLOWED_NAMESPACES`` that jsonargparse would
import, before it imports anything. ``check_config_files`` reads each ``--config`` file
through the bounded reader before jsonargparse opens it (it would read ``/dev/zero`` for
ever).
"""

from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

import yaml
from jsonargparse import get_loader, set_dumper, set_loader
from jsonargparse._loaders_dumpers import dumpers  # no public getter; YAML's is reused as is

from stereo_lightning.studio.plain_yaml import (
    ConfigRefused,
    load_plain_yaml,
    read_config_text,
)

ALLOWED_NAMESPACES = ("stereo_lightning.", "lightning.", "pytorch_lightning.", "torch.")
# A callback whose hooks are callables named in the config: code, whatever namespace it is in.
REFUSED_CLASSES = ("LambdaCallback",)
# The parser mode the training CLI parses in: YAML, through the checks here.
TRUSTED_MODE = "stereo_lightning_yaml"
CONFIG_OPTIONS = ("--config", "-c")

_JSONARGPARSE_YAML = get_loader("yaml")  # what the checked text is then parsed by
_DOTTED_NAME = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+")
# The ends of file names, which look like dotted names ("model.yaml") and import nothing.
_FILE_SUFFIXES = frozenset(
    "yaml yml json ckpt pt pth parquet npz npy onnx png jpg txt csv md log".split()
)


class UntrustedConfig(Exception):
    """A config (file or value) refused: it names code outside the allowed namespaces, or
    breaks the bounded reader's rules. Not a YAMLError, not a ValueError: jsonargparse takes
    those as "not YAML" or "try the next type" and would go on with the raw string."""


def trusted_yaml_load(text: str):
    """jsonargparse's YAML loader behind this module's checks (see the module)."""
    try:
        check_names(load_plain_yaml(text))
    except ConfigRefused as error:
        raise UntrustedConfig(str(error)) from None
    except yaml.YAMLError:
        pass  # not YAML: jsonargparse's own loader says so, or takes the value as a string
    return _JSONARGPARSE_YAML(text)


def check_names(value, where: str = "") -> None:
    """Refuse a dotted name outside ``ALLOWED_NAMESPACES`` that is importable (``os.system``,
    ``subprocess.run``) anywhere in ``value``, and any ``REFUSED_CLASSES``."""
    if isinstance(value, dict):
        for key, item in value.items():
            check_names(item, f"{where}.{key}" if where else str(key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            check_names(item, f"{where}[{index}]")
    elif isinstance(value, str):
        name = value.strip()
        label = f"{where}: " if where else ""
        if name.rpartition(".")[2] in REFUSED_CLASSES:
            raise ConfigRefused(
                f"{label}{name} is refused: its hooks are callables named in the config (code)"
            )
        if _names_code(name) and not name.startswith(ALLOWED_NAMESPACES):
            raise ConfigRefused(
                f"{label}{name} is refused: a training config may name only classes of "
                f"{', '.join(n.rstrip('.') for n in ALLOWED_NAMESPACES)}"
            )


def _names_code(name: str) -> bool:
    """Whether jsonargparse could import ``name``: a dotted name whose first part is an
    installed module (found without importing it), and not a file's name."""
    if not _DOTTED_NAME.fullmatch(name) or name.rpartition(".")[2].lower() in _FILE_SUFFIXES:
        return False
    if os.path.exists(name):
        return False
    try:
        return importlib.util.find_spec(name.partition(".")[0]) is not None
    except (ImportError, ValueError):
        return False


def check_config_files(args: list[str]) -> None:
    """Each ``--config`` file of ``args`` read through the bounded reader and checked as a
    value would be, naming the file in the one line; a device or FIFO named by any argument
    is refused too (jsonargparse would read it as a config)."""
    for index, arg in enumerate(args):
        option, equals, inline = arg.partition("=")
        if option in CONFIG_OPTIONS and equals:
            path = inline
        elif arg in CONFIG_OPTIONS and index + 1 < len(args):
            path = args[index + 1]
        else:
            if _is_special_file(arg):
                raise UntrustedConfig(f"{arg}: not a regular file (a device or FIFO)")
            continue
        if not Path(path).exists():
            continue  # jsonargparse says so, or takes the value as a config string
        try:
            check_names(load_plain_yaml(read_config_text(path)))
        except ConfigRefused as error:
            raise UntrustedConfig(f"--config {path}: {error}") from None
        except yaml.YAMLError as error:
            first = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise UntrustedConfig(f"--config {path}: not valid YAML ({first})") from None


def _is_special_file(arg: str) -> bool:
    try:
        return Path(arg).exists() and not (Path(arg).is_file() or Path(arg).is_dir())
    except (OSError, ValueError):
        return False


set_loader(TRUSTED_MODE, trusted_yaml_load, exceptions=(yaml.YAMLError,))
set_dumper(TRUSTED_MODE, dumpers["yaml"])  # a config in this mode is dumped as YAML

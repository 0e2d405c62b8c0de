"""YAML for config files, read through one bounded reader as plain data.

Every config this project reads (render, degrade, sweeps, training) comes through here:

* at most ``MAX_CONFIG_BYTES``, checked before reading: ``/dev/zero``, a FIFO or a 50 MB file
  is refused at once instead of hanging whatever parses it;
* UTF-8 only: a UTF-16 or binary file is one line, not a ``UnicodeDecodeError`` traceback;
* no aliases: ``yaml.safe_load`` refuses tags that build Python objects, but expands aliases,
  and nine levels of nine aliases each make a few hundred bytes into 9⁹ nodes, which hangs
  whatever walks the result. No config of this project needs an alias, so every alias is
  refused before anything expands, with the line it is on;
* no duplicate keys: YAML lets the last one win silently, and a second ``trainer:`` once
  dropped a run's logger. Refused with both lines.

Every refusal is a ``yaml.YAMLError`` (a ``ConfigRefused``): the callers' one-line handlers
for bad YAML cover them. Pure Python: Blender's interpreter imports it too.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import yaml

MAX_CONFIG_BYTES = 1 << 20  # 1 MiB: the largest config in configs/ is a few kB


class ConfigRefused(yaml.YAMLError):
    """A config file or text this reader does not take (too large, not UTF-8, an alias, a
    duplicate key)."""


class AliasRefused(ConfigRefused):
    """A YAML alias (``*name``) in a config file."""


class DuplicateKeyRefused(ConfigRefused):
    """A key given twice in one mapping."""


class _PlainLoader(yaml.SafeLoader):
    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise AliasRefused(
                f"line {event.start_mark.line + 1}: YAML alias *{event.anchor} refused "
                "(config files take plain values; write the value out)"
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        first_lines = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = first_lines.setdefault(key, key_node.start_mark.line + 1)
            except TypeError:  # an unhashable key: the safe constructor refuses it itself
                continue
            if first != key_node.start_mark.line + 1:
                raise DuplicateKeyRefused(
                    f"line {key_node.start_mark.line + 1}: duplicate key {key!r} (first on "
                    f"line {first}; YAML would silently keep only the last)"
                )
        return super().construct_mapping(node, deep)


def load_plain_yaml(text: str):
    """The document in ``text`` as plain Python values; raises yaml.YAMLError (a
    ``ConfigRefused`` for an alias, a duplicate key or a text over the size limit) on
    anything else."""
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigRefused(f"{len(text)} characters, more than a config may hold ({_limit()})")
    return yaml.load(text, Loader=_PlainLoader)


def read_config_text(path: str | os.PathLike) -> str:
    """A config file's text: a regular file of at most ``MAX_CONFIG_BYTES``, in UTF-8.
    Raises ``ConfigRefused`` otherwise, ``OSError`` where it cannot be read at all."""
    path = Path(path)
    mode = path.stat().st_mode
    if not stat.S_ISREG(mode):
        raise ConfigRefused("not a regular file (a device, FIFO or folder); give a config file")
    with path.open("rb") as handle:
        # Read one byte past the limit, never more: a file that grows as it is read (or lies
        # about its size) is refused as surely as one that is large from the start.
        content = handle.read(MAX_CONFIG_BYTES + 1)
    if len(content) > MAX_CONFIG_BYTES:
        raise ConfigRefused(f"larger than a config may be ({_limit()})")
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ConfigRefused(
            f"not UTF-8 text (byte {error.start}: {content[error.start : error.start + 1]!r}); "
            "save it as UTF-8"
        ) from None


def read_plain_yaml(path: str | os.PathLike):
    return load_plain_yaml(read_config_text(path))


def _limit() -> str:
    return f"{MAX_CONFIG_BYTES // (1 << 20)} MiB"

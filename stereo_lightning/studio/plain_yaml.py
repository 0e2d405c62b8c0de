"""YAML for config files, read as plain data: the safe loader's types and no aliases.

``yaml.safe_load`` already refuses tags that build Python objects, but it expands aliases: nine
levels of nine aliases each make a few hundred bytes into 9⁹ nodes, which hangs whatever walks
the result (the render's unknown-key check never got to report). No config of this project
needs an alias, so every alias is refused before anything expands, with the line it is on.
"""

from __future__ import annotations

from pathlib import Path

import yaml


class AliasRefused(yaml.YAMLError):
    """A YAML alias (``*name``) in a config file."""


class _NoAliasLoader(yaml.SafeLoader):
    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise AliasRefused(
                f"line {event.start_mark.line + 1}: YAML alias *{event.anchor} refused "
                "(config files take plain values; write the value out)"
            )
        return super().compose_node(parent, index)


def load_plain_yaml(text: str):
    """The document in ``text`` as plain Python values; raises yaml.YAMLError (an
    ``AliasRefused`` for an alias) on anything else."""
    return yaml.load(text, Loader=_NoAliasLoader)


def read_plain_yaml(path: Path):
    return load_plain_yaml(Path(path).read_text())

"""The project's one rule for bad input: one line naming the problem, exit status 2.

Every error a user's input can cause (a config key that does not exist, a value out of range,
a missing or truncated file, a dataset, manifest or checkpoint of another kind) is an
``InputError``; its message is the whole line. ``exit_on_input_error`` is the handler the
commands share. Pure Python: Blender's interpreter imports it too.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import wraps

EXIT_INPUT_ERROR = 2


class InputError(ValueError):
    """Bad input: the message is the one line printed; nothing already written is touched."""


def exit_on_input_error(main: Callable[..., int]) -> Callable[..., int]:
    """A command's ``main`` that prints ``error: <message>`` and returns 2 on InputError."""

    @wraps(main)
    def guarded(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except InputError as error:
            print(f"error: {error}", file=sys.stderr)
            return EXIT_INPUT_ERROR

    return guarded

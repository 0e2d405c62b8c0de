"""Blender's own chatter during a render, kept off the terminal.

Every render prints ``Saved: '…/.tmp-…'`` for each file it writes and, on a machine without a
display, ``EGL Error (0x3009)`` lines when Workbench opens its GPU context; both come from C, on
the process's file descriptors, so ``sys.stdout`` cannot filter them. ``quiet_render()`` points
descriptors 1 and 2 at a temporary file for the render and then passes on every line that is
not one of those, so real warnings and errors still reach the terminal."""

from __future__ import annotations

import os
import re
import sys
import tempfile
from contextlib import contextmanager

# Blender 5's log lines carry a prefix: "00:00.649  render           | Saved: '…'".
CHATTER = re.compile(
    rb"^(?:[\d:.]+\s+\S+\s+\|\s+)?(?:Saved: |EGL Error \(0x[0-9a-fA-F]+\)|Time: \d|\s*$)"
)


@contextmanager
def quiet_render():
    if os.environ.get("STEREO_LIGHTNING_BLENDER_VERBOSE"):
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    with tempfile.TemporaryFile() as capture:
        try:
            for fd in (1, 2):
                os.dup2(capture.fileno(), fd)
            yield
        finally:
            for fd, copy in saved.items():
                os.dup2(copy, fd)
                os.close(copy)
            capture.seek(0)
            kept = [line for line in capture.read().splitlines(True) if not CHATTER.match(line)]
            if kept:
                os.write(2, b"".join(kept))

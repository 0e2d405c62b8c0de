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

import os
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("agg")

REPO = Path(__file__).resolve().parents[1]

# Tests compare numbers across code paths; the CPU-dependent bf16 default would make them differ
# between machine types. The default itself is tested with the flags patched (test_hardware).
os.environ.setdefault("STEREO_PRECISION", "fp32")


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

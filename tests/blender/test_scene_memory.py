"""Long bpy sessions must not grow: 500 pairs (with depth and masks) keep the RSS flat."""

import json
import subprocess
import sys

import pytest

from tests.helpers import REPO


@pytest.mark.slow
def test_resident_memory_stays_flat_over_500_pairs():
    command = [sys.executable, str(REPO / "scripts" / "bench_render.py"), "--only", "memory",
               "--memory-frames", "500"]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, cwd=REPO, timeout=1800)
    assert result.returncode == 0, result.stderr[-2000:]
    records = {r["name"]: r["value"] for r in map(json.loads, result.stdout.splitlines())}
    early = records["render_memory_64x36_rss_after_50_pairs"]
    end = records["render_memory_64x36_rss_after_500_pairs"]
    # Flat: under 20 MiB over 450 pairs (2,700 renders), i.e. under ~7 KiB a render.
    assert end - early < 20.0, records

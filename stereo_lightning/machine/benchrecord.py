"""Benchmark records: every figure `make bench` produces lands in benchmarks.json.

A record is {name, value, unit, command, date, machine}; merging replaces the record of the
same name and machine type, so a rerun updates its figure in place, another machine type's
figure stays beside it, and old ones stay comparable in git history.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import re
import sys
from pathlib import Path

from stereo_lightning.machine.joblock import exclusive


def machine_description() -> str:
    """'AMD EPYC (avx512_bf16), 2 cores, Python 3.11.7': the model name alone does not tell
    the machine types apart (an AMD EPYC comes with and without bf16 units), its bf16 flags do."""
    from stereo_lightning.machine.hardware import BF16_FLAGS, cpu_flags, cpu_model

    units = [flag for flag in BF16_FLAGS if flag in cpu_flags()]
    kind = " + ".join(units) if units else "no bf16 units"
    return f"{cpu_model()} ({kind}), {os.cpu_count()} cores, Python {platform.python_version()}"


def machine_type(entry: dict) -> str:
    """A record's machine without the Python version: what its figures depend on (the tables
    of BENCHMARKS.md and the README group by it)."""
    return re.sub(r",\s*Python [0-9.]+$", "", entry.get("machine", "")).strip()


def record(
    name: str, value: float, unit: str, command: str | None = None, precision: str | None = None
) -> dict:
    """One figure; ``precision`` (e.g. "bf16-mixed", "fp32") where the figure depends on it."""
    entry = {
        "name": name,
        "value": float(value),
        "unit": unit,
        "command": command or " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": machine_description(),
    }
    if precision is not None:
        entry["precision"] = precision
    return entry


def with_interval(
    stem: str, value: float, bounds, unit: str, command: str | None = None,
    precision: str | None = None, suffix: str = "",
) -> list[dict]:  # fmt: skip
    """A figure and its interval: ``<stem><suffix>``, ``<stem>_low<suffix>`` and
    ``<stem>_high<suffix>`` (``suffix`` the unit's, e.g. "_m")."""
    low, high = bounds
    return [record(f"{stem}{end}{suffix}", v, unit, command, precision)
            for end, v in (("", value), ("_low", low), ("_high", high))]  # fmt: skip


def skipped(name: str, unit: str, reason: str, command: str | None = None) -> dict:
    """A figure deliberately not measured on this machine (e.g. a precision the CPU emulates):
    recorded with no value and the reason, so that a reader sees the gap and why."""
    entry = record(name, 0.0, unit, command)
    entry["value"] = None
    entry["skipped"] = reason
    return entry


def merge_into(path: Path, records: list[dict]) -> None:
    """Merge records into the JSON list at path (atomically), replacing the same figure's
    record of the same machine type."""
    path = Path(path)
    with exclusive(path):  # two jobs finishing together must not drop each other's records
        existing = json.loads(path.read_text()) if path.exists() else []
        # One record per figure and machine type: a rerun replaces its own machine's figure,
        # another machine's stays beside it (compared as ratios of one run, never across).
        latest = {(r["name"], machine_type(r)): r for r in existing}
        latest.update({(r["name"], machine_type(r)): r for r in records})
        tmp = path.with_suffix(".json.tmp")
        ordered = sorted(latest.values(), key=lambda r: (r["name"], machine_type(r)))
        tmp.write_text(json.dumps(ordered, indent=2) + "\n")
        os.replace(tmp, path)


def emit(records: list[dict], out: Path | None) -> None:
    for r in records:
        print(json.dumps(r))
    if out is not None:
        merge_into(out, records)

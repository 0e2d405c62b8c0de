"""What this machine's CPU computes natively, read from /proc/cpuinfo (no torch import).

The project runs on CPUs that differ from session to session: on one with AMX-BF16 or
AVX512-BF16, bf16 matrix products run faster than fp32 (about 5× with AMX; 2.3× on an AMD EPYC
with AVX512-BF16 alone) and training and inference default to bf16; elsewhere bf16 is emulated
(slower than fp32), so fp32 stays the default.
"""

from __future__ import annotations

import functools
import os
import platform
from pathlib import Path

BF16_FLAGS = ("amx_bf16", "avx512_bf16")
PRECISION_ENV = "STEREO_PRECISION"  # "bf16" or "fp32": overrides the choice from the flags


@functools.lru_cache(maxsize=1)
def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    if not cpuinfo.exists():
        return frozenset()
    for line in cpuinfo.read_text().splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def native_bf16(flags: frozenset[str] | None = None) -> bool:
    """True when the CPU multiplies bf16 matrices in hardware (AMX or AVX512-BF16)."""
    flags = cpu_flags() if flags is None else flags
    return any(flag in flags for flag in BF16_FLAGS)


def emulation_reason(precision: str, flags: frozenset[str] | None = None) -> str | None:
    """Why ``precision`` must not be timed, tested at size or defaulted to on this CPU, or None
    where it runs natively. bf16 without AMX or AVX512-BF16 is emulated: measured on the AMD
    EPYC type, a bf16 matrix product ran about 30× slower than fp32 (a 2048³ one takes minutes).
    """
    if precision.lower().startswith("bf16") and not native_bf16(flags):
        return f"bf16 is emulated on this CPU ({cpu_model()}: neither {' nor '.join(BF16_FLAGS)})"
    return None


def default_precision(flags: frozenset[str] | None = None) -> str:
    """ "bf16" where the CPU computes it natively, else "fp32"; $STEREO_PRECISION wins."""
    chosen = os.environ.get(PRECISION_ENV, "").strip().lower()
    if chosen:
        if chosen not in ("bf16", "fp32"):
            raise ValueError(f"{PRECISION_ENV} must be bf16 or fp32, got {chosen!r}")
        return chosen
    return "bf16" if native_bf16(flags) else "fp32"


def default_trainer_precision(flags: frozenset[str] | None = None) -> str:
    """The Lightning precision for CPU training: "bf16-mixed" where bf16 is native."""
    return "bf16-mixed" if default_precision(flags) == "bf16" else "32-true"

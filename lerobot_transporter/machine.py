"""What machine this is: the CPU's model name and feature flags (pure Python, no torch).

Benchmarks write the CPU model next to every table; ``policy.precision`` reads the flags to
decide where bfloat16 is native.
"""

from __future__ import annotations

import platform
from pathlib import Path

CPUINFO = "/proc/cpuinfo"


def _cpuinfo_lines(path: str = CPUINFO) -> list[str]:
    try:
        return Path(path).read_text().splitlines()
    except OSError:
        return []


def cpu_model(path: str = CPUINFO) -> str:
    """The CPU's model name as /proc/cpuinfo (and lscpu) gives it, else platform's guess."""
    for line in _cpuinfo_lines(path):
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def cpu_flags(path: str = CPUINFO) -> set[str]:
    """The CPU's feature flags (x86 ``flags``, arm ``Features``); empty where unknown."""
    for line in _cpuinfo_lines(path):
        if line.startswith(("flags", "Features")):
            return set(line.split(":", 1)[1].split())
    return set()

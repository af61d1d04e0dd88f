"""What a run will need of the machine, estimated before anything is allocated."""

from __future__ import annotations

import os

# Bytes per particle of a run: the engine's state, lists and per-thread buffers
# (~0.7 kB, docs/benchmarks.md), the charge placement grid and settling run, and the
# frame being written, with room to spare.
BYTES_PER_PARTICLE = 2048


def available_memory() -> int:
    """Memory [bytes] the system can give without swapping (MemAvailable), or the total."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: no limit


def gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"

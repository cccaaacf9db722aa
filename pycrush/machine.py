"""A one-line description of the machine a run ran on, kept with its results: wall times
mean nothing without it (results.h5:/run attrs ``machine``; the study report lists them)."""
from __future__ import annotations

import os
import platform
from functools import lru_cache


@lru_cache(maxsize=1)
def describe() -> str:
    """e.g. ``x86_64, AMD EPYC 7B13, 2 cores, Linux``."""
    model = ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    model = model or platform.processor() or "unknown processor"
    return f"{platform.machine() or 'unknown'}, {model}, {os.cpu_count() or '?'} cores, {platform.system()}"

"""This process's memory use (peak and current resident set size), for progress lines and benchmarks."""

from __future__ import annotations

import os
import resource
import sys

__all__ = ["current_rss_mb", "peak_rss_mb"]


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB), from ``getrusage``."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # Linux reports KiB, macOS bytes.
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def current_rss_mb() -> float | None:
    """Current resident set size (MiB), from psutil if installed, else ``/proc/self/statm``."""
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        try:
            with open("/proc/self/statm") as f:
                pages = int(f.read().split()[1])
            return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
        except (OSError, ValueError):
            return None

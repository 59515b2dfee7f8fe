"""Summaries of repeated timings, log-log growth fits, peak memory and the machine."""

from __future__ import annotations

import os
import platform
import resource
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = [
    "PEAK_MEMORY_METHOD",
    "PeakMemory",
    "growth",
    "machine_description",
    "summarize",
]

_STATUS = Path("/proc/self/status")
_CLEAR_REFS = Path("/proc/self/clear_refs")


def summarize(seconds: Sequence[float]) -> dict:
    """Median, spread (min, max, quartiles) and the raw values of repeated timings, seconds."""
    values = [float(v) for v in seconds]
    q1, q3 = (np.percentile(values, [25, 75]).tolist()) if values else (float("nan"),) * 2
    return {
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
        "q1": q1,
        "q3": q3,
        "n": len(values),
        "values": values,
    }


def growth(sizes: Sequence[float], seconds: Sequence[float]) -> dict:
    """Least-squares slope of log(time) on log(size), and what it says in words.

    A slope near 1 is linear growth, below it sub-linear (fixed costs dominate, or the
    work does not grow with the input), near 0 flat.
    """
    if len(sizes) < 2:
        return {"loglog_slope": None, "growth": "one point: no fit"}
    slope = float(np.polyfit(np.log(sizes), np.log(seconds), 1)[0])
    if slope < 0.15:
        word = "flat"
    elif slope < 0.85:
        word = "sub-linear"
    elif slope <= 1.15:
        word = "linear"
    else:
        word = "super-linear"
    return {"loglog_slope": slope, "growth": word}


def _status_kib(key: str) -> int | None:
    try:
        for line in _STATUS.read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _can_reset_peak() -> bool:
    try:
        _CLEAR_REFS.write_text("5")
    except OSError:
        return False
    return _status_kib("VmHWM") is not None


_RESETTABLE = sys.platform.startswith("linux") and _can_reset_peak()
PEAK_MEMORY_METHOD = (
    "peak resident set size (Linux VmHWM in /proc/self/status), reset through "
    "/proc/self/clear_refs before each measured run; delta = peak minus the RSS before the run"
    if _RESETTABLE
    else "resource.getrusage ru_maxrss: peak RSS over the process lifetime (not resettable "
    "here, so a later, smaller run repeats an earlier peak)"
)


class PeakMemory:
    """``with PeakMemory() as peak: ...`` then ``peak.peak_mb`` and ``peak.delta_mb``."""

    def __enter__(self) -> PeakMemory:
        if _RESETTABLE:
            _CLEAR_REFS.write_text("5")
        self.before_mb = (_status_kib("VmRSS") or 0) / 1024
        return self

    def __exit__(self, *exc) -> None:
        if _RESETTABLE:
            self.peak_mb = (_status_kib("VmHWM") or 0) / 1024
        else:
            self.peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        self.delta_mb = max(0.0, self.peak_mb - self.before_mb)


def machine_description() -> dict:
    """Cores, threads, versions and load: what a reader needs to compare two runs."""
    import e3nn
    import torch

    info = {
        "hostname": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_model": _cpu_model(),
        "logical_cores": os.cpu_count(),
        "affinity_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0,
        "memory_gib": _memory_gib(),
        "python": sys.version.split()[0],
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "e3nn": e3nn.__version__,
        "numpy": np.__version__,
        "cuda_available": torch.cuda.is_available(),
        "cuda_device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }
    try:
        from importlib.metadata import version

        info["rclpy"] = version("ros-jazzy-rclpy")
    except Exception:  # noqa: BLE001 - optional: not every install has the ROS wheels
        info["rclpy"] = None
    return info


def load_average() -> list[float]:
    """1, 5 and 15 minute load averages (other users' work shows up here)."""
    return [round(v, 2) for v in os.getloadavg()]


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _memory_gib() -> float | None:
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        return round(kib / 2**20, 1)
    except (OSError, ValueError, IndexError):
        return None

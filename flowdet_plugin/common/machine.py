"""What a timing ran on: CPU, threads, torch device, and the CPU share the hypervisor stole."""

from __future__ import annotations

import os
import platform
from pathlib import Path

import torch


def _cpu_ticks() -> tuple[int, int]:
    """(steal, total) jiffies from /proc/stat; (0, 0) where there is none (not Linux)."""
    stat = Path("/proc/stat")
    if not stat.exists():
        return 0, 0
    values = [int(v) for v in stat.read_text().splitlines()[0].split()[1:]]
    return values[7] if len(values) > 7 else 0, sum(values)


class StealMeter:
    """Fraction of CPU time stolen by the hypervisor between ``start()`` and ``fraction()``.

    Timings on a shared VM move with it (up to 2.5x measured here), so every timing reports it.
    """

    def __init__(self) -> None:
        self.start()

    def start(self) -> None:
        """Starts a new measurement interval from the current CPU counters."""
        self._steal, self._total = _cpu_ticks()

    def fraction(self) -> float | None:
        """Share of CPU time stolen since ``start()`` (3 decimals); None where no CPU time was counted."""
        steal, total = _cpu_ticks()
        return round((steal - self._steal) / (total - self._total), 3) if total > self._total else None


def machine_info() -> dict:
    """CPU model and count, Python, torch version, threads and CUDA device (if any)."""
    cpu = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [
            line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")
        ]
        cpu = names[0] if names else cpu
    return {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }

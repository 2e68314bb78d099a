"""What machine a measurement ran on: named in every benchmark table and agent record."""

from __future__ import annotations

import os
import platform


def machine_description() -> str:
    """CPU model and core count, and the Python that ran."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}"

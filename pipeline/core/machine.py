"""What machine a measurement ran on (named in every benchmark table and agent record), and the
threads every stage runs torch and JAX on."""

from __future__ import annotations

import os
import platform

# Every stage that runs torch uses one thread: the networks are small enough to gain little from
# more, the numbers then depend on the seed and not on the core count (or OMP_NUM_THREADS), and two
# queued experiments (`dvc queue start -j 2`) share a 2-core machine without oversubscribing it.
TORCH_THREADS = 1
# The same for JAX (the SBX backend): XLA's CPU client reads this when JAX first starts. One thread
# measured as fast as XLA's default for these networks (`python -m pipeline bench agents`).
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def machine_description() -> str:
    """CPU model and core count, and the Python that ran."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}"


def use_torch_threads() -> None:
    """Put torch on ``TORCH_THREADS`` intra-op threads, and JAX, when it starts later, on one."""
    import torch  # here, so that reading the machine's description does not load torch

    torch.set_num_threads(TORCH_THREADS)
    os.environ.setdefault("XLA_FLAGS", XLA_ONE_THREAD)

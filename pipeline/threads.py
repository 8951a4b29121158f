"""How many threads torch may use in this process.

``threads: auto`` gives torch one intra-op thread. Measured on 2 cores (cold runs, 128
paths; ``python bench/parallel_bench.py`` and ``bench/pipeline_bench.py threads=2``):
one thread took 0.77x the wall time of two on a vector image at 256 px, 0.69x on a photo,
0.94x at 512 px and 0.91x at 1024 px. The method is thousands of small and middling tensor
operations a step (one per path and box), for which waking and joining a second thread
costs more than it brings; only the largest operations of the structure stage at 1024 px
gained (8 %). One thread per process also means runs side by side never oversubscribe the
cores, whatever their number: the cores are used by running jobs side by side (a joblib
sweep, several commands). Idle threads sleep instead of spinning (OMP_WAIT_POLICY=PASSIVE,
set before torch starts its pool) where more are asked for: spinning threads of two
processes on 2 cores once made two runs side by side 19x as slow as one. An explicit
OMP_NUM_THREADS in the environment, or an integer ``threads``, wins.
"""
from __future__ import annotations

import os
import sys
from contextlib import contextmanager

AUTO_THREADS = 1


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def count_setting(name: str, setting, auto: int) -> int:
    """A setting that is "auto" (giving ``auto``) or an integer >= 1; raises ``ValueError``
    naming the setting ``name`` for anything else."""
    if setting == "auto":
        return auto
    if isinstance(setting, bool) or not isinstance(setting, int) or setting < 1:
        raise ValueError(f"{name} must be auto or an integer >= 1, got {setting!r}")
    return setting


def choose_threads(setting) -> int:
    """Threads for one process: ``setting`` is an int >= 1, or "auto" (``AUTO_THREADS``)."""
    return count_setting("threads", setting, AUTO_THREADS)


def apply_thread_policy(setting) -> int:
    """Decide this process's torch threads by ``choose_threads`` (an explicit
    OMP_NUM_THREADS wins over auto) and apply them; return them.

    Before torch is imported the decision goes into the environment that torch reads when
    it starts (so a fully cached run never imports torch); after, through torch itself.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    explicit = os.environ.get("OMP_NUM_THREADS", "")
    if setting == "auto" and explicit.isdigit() and int(explicit) >= 1:
        threads = int(explicit)
    else:
        threads = choose_threads(setting)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return threads


@contextmanager
def threads_restored():
    """On leaving, give this process back the thread settings a run's policy changes: the
    OMP_NUM_THREADS and OMP_WAIT_POLICY variables, and torch's thread count where torch was
    already imported (for callers that run the method inside their own process)."""
    names = ("OMP_NUM_THREADS", "OMP_WAIT_POLICY")
    saved = {name: os.environ.get(name) for name in names}
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else None
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        if threads is not None:
            torch.set_num_threads(threads)

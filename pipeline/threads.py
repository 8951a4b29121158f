"""How many threads torch may use in this process.

Two processes that each let torch start one spinning OpenMP thread per core fight for the
cores: on 2 cores, two runs side by side took 19x as long as one. The policy: idle threads
sleep instead of spinning (OMP_WAIT_POLICY=PASSIVE, set before torch starts its pool), and
``threads: auto`` gives this process its share of the cores: the cores it may run on,
divided among the jobs of a parallel sweep, less what other processes keep busy (the
1-minute load average) when the machine is already loaded. An explicit OMP_NUM_THREADS
in the environment, or an integer ``threads``, wins.
"""
from __future__ import annotations

import os
import sys


def available_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def choose_threads(setting, cores: int, jobs: int = 1, load: float = 0.0) -> int:
    """Threads for one process: ``setting`` (an int >= 1, or "auto"), ``cores`` it may use,
    ``jobs`` running side by side in its sweep, ``load`` busy cores outside it."""
    if setting != "auto":
        if isinstance(setting, bool) or not isinstance(setting, int) or setting < 1:
            raise ValueError(f"threads must be auto or an integer >= 1, got {setting!r}")
        return setting
    share = max(1, cores // max(1, jobs))
    free = max(1, cores - int(round(load)))
    return max(1, min(share, free))


_chosen: int | None = None  # decided once a process: later jobs of a sequential sweep would see their own load


def apply_thread_policy(setting, jobs: int = 1) -> int:
    """Decide this process's torch threads by ``choose_threads`` and apply them; return them.

    Before torch is imported the decision goes into the environment that torch reads when
    it starts (so a fully cached run never imports torch); after, through torch itself.
    """
    global _chosen
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if setting != "auto":
        threads = choose_threads(setting, available_cores())
    else:
        if _chosen is None:
            explicit = os.environ.get("OMP_NUM_THREADS", "")
            _chosen = int(explicit) if explicit.isdigit() and int(explicit) >= 1 else \
                choose_threads("auto", available_cores(), jobs, _load())
        threads = _chosen
    os.environ["OMP_NUM_THREADS"] = str(threads)
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return threads


def _load() -> float:
    """The 1-minute load average: how many cores other processes keep busy."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return 0.0

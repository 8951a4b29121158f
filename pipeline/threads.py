"""How many threads torch may use in this process.

Two processes that each let torch start one spinning OpenMP thread per core fight for the
cores: on 2 cores, two runs side by side took 19x as long as one. The policy: idle threads
sleep instead of spinning (OMP_WAIT_POLICY=PASSIVE, set before torch starts its pool), and
``threads: auto`` gives this process its share of the cores: the cores it may run on,
divided among the jobs of a parallel sweep, less the cores other processes keep busy
when the machine is already loaded. Busy cores are measured over a tenth of a second
(/proc/stat), not by the load average: that average lags by a minute, so each run of a
plain sequential loop would see the one before it and take a single thread. An explicit
OMP_NUM_THREADS in the environment, or an integer ``threads``, wins.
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
                choose_threads("auto", available_cores(), jobs, busy_cores())
        threads = _chosen
    os.environ["OMP_NUM_THREADS"] = str(threads)
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return threads


def cpu_times(text: str) -> tuple[int, int, int]:
    """(CPUs, busy ticks, idle ticks) from the text of /proc/stat; busy is user, nice,
    system, irq and softirq time, idle is idle and iowait time (steal, time the host gave
    to others, is neither: it is not a process here)."""
    lines = text.splitlines()
    fields = [int(value) for value in lines[0].split()[1:]] + [0] * 8
    user, nice, system, idle, iowait, irq, softirq = fields[:7]
    cpus = sum(1 for line in lines[1:] if line.startswith("cpu"))
    return max(1, cpus), user + nice + system + irq + softirq, idle + iowait


def busy_between(before: tuple[int, int, int], after: tuple[int, int, int]) -> float:
    """How many CPUs were busy on average between two ``cpu_times`` readings."""
    busy, idle = after[1] - before[1], after[2] - before[2]
    return after[0] * busy / (busy + idle) if busy + idle > 0 else 0.0


def busy_cores(interval: float = 0.1) -> float:
    """How many cores other processes keep busy now (this one sleeps while it measures):
    /proc/stat read ``interval`` seconds apart, or the 1-minute load average where there is
    no /proc/stat."""
    import time

    try:
        with open("/proc/stat") as stat:
            before = cpu_times(stat.read())
        time.sleep(interval)
        with open("/proc/stat") as stat:
            after = cpu_times(stat.read())
        return busy_between(before, after)
    except (OSError, ValueError, IndexError):
        try:
            return os.getloadavg()[0]
        except (AttributeError, OSError):
            return 0.0

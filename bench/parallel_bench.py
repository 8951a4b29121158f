"""One run alone against two runs side by side, each with a cold cache of its own.

    python bench/parallel_bench.py                         # 64 paths at 128 px, the bundled sample
    python bench/parallel_bench.py num_paths=128 canvas.size=256 --threads auto 2

Prints the wall time of one run, of two started together (and their ratio: 2.0 is a fair
share of the cores, above it the runs fight), for each ``--threads`` setting. Nothing else
may run on the machine meanwhile. OMP_NUM_THREADS is removed from the runs' environment so
that the project's own thread policy decides.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def start(overrides: list[str], threads: str, folder: Path) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    env["LAYERVEC_CACHE_DIR"] = str(folder / "cache")
    return subprocess.Popen([sys.executable, str(REPO / "run.py"), *overrides, f"threads={threads}",
                             f"hydra.run.dir={folder / 'run'}"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def wall(overrides: list[str], threads: str, copies: int) -> float:
    with tempfile.TemporaryDirectory() as root:
        began = time.perf_counter()
        runs = [start(overrides, threads, Path(root) / str(k)) for k in range(copies)]
        for process in runs:
            _, error = process.communicate()
            if process.returncode:
                raise SystemExit(f"a run failed: {error.decode().strip().splitlines()[-1:]}")
        return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", default=None)
    parser.add_argument("--threads", nargs="*", default=["auto"])
    args = parser.parse_args()
    overrides = args.overrides or ["num_paths=64", "canvas.size=128"]
    print(f"cores: {len(os.sched_getaffinity(0))}; runs: {' '.join(overrides)}")
    print("| threads | one run s | two side by side s | ratio |")
    print("|---|---|---|---|")
    for threads in args.threads:
        one = wall(overrides, threads, 1)
        two = wall(overrides, threads, 2)
        print(f"| {threads} | {one:.1f} | {two:.1f} | {two / one:.2f} |")


if __name__ == "__main__":
    main()

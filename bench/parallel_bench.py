"""One run alone against two runs side by side, each with a cold cache of its own.

    python bench/parallel_bench.py                         # 64 paths at 128 px, the bundled sample
    python bench/parallel_bench.py num_paths=128 canvas.size=256 --threads auto 2
    python bench/parallel_bench.py --sweep 4               # a 4-job joblib sweep against the same jobs in turn

Prints the wall time of one run, of two started together (and their ratio: 2.0 is a fair
share of the cores, above it the runs fight), for each ``--threads`` setting. With
``--sweep N``: an N-job sweep over seeds, one job after another (the basic launcher) and
side by side (joblib, N jobs), one shared cold cache each; a ratio above 1 means the
parallel sweep is slower. Nothing else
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


def sweep(overrides: list[str], jobs: int, parallel: bool) -> float:
    seeds = ",".join(str(k) for k in range(jobs))
    launcher = ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs}"] if parallel else []
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    with tempfile.TemporaryDirectory() as root:
        env["LAYERVEC_CACHE_DIR"] = str(Path(root) / "cache")
        began = time.perf_counter()
        done = subprocess.run([sys.executable, str(REPO / "run.py"), "-m", *launcher, *overrides, f"seed={seeds}",
                               f"hydra.sweep.dir={Path(root) / 'sweep'}"], env=env, capture_output=True, text=True)
        if done.returncode:
            raise SystemExit(f"the sweep failed: {done.stderr.strip().splitlines()[-1:]}")
        return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", default=None)
    parser.add_argument("--threads", nargs="*", default=["auto"])
    parser.add_argument("--sweep", type=int, default=0, help="time an N-job sweep in turn and with joblib instead")
    args = parser.parse_args()
    overrides = args.overrides or ["num_paths=64", "canvas.size=128"]
    print(f"cores: {len(os.sched_getaffinity(0))}; runs: {' '.join(overrides)}")
    if args.sweep:
        in_turn = sweep(overrides, args.sweep, parallel=False)
        side_by_side = sweep(overrides, args.sweep, parallel=True)
        print(f"| {args.sweep} jobs | in turn s | joblib s | ratio |\n|---|---|---|---|\n"
              f"| seeds 0..{args.sweep - 1} | {in_turn:.1f} | {side_by_side:.1f} | {side_by_side / in_turn:.2f} |")
        return
    print("| threads | one run s | two side by side s | ratio |")
    print("|---|---|---|---|")
    for threads in args.threads:
        one = wall(overrides, threads, 1)
        two = wall(overrides, threads, 2)
        print(f"| {threads} | {one:.1f} | {two:.1f} | {two / one:.2f} |")


if __name__ == "__main__":
    main()

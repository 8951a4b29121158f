"""Forward + backward time and peak memory of the rasterizer on random star-shaped paths.

    python bench/raster_bench.py                      # the whole table
    python bench/raster_bench.py --paths 128 --segments 8 --size 256 --json

Stars: ``segments`` straight-ish cubic segments around a centre, radius 3-20 % of the
canvas with random jitter per vertex; fills random RGBA. The loss is the MSE to a random
target. Times are medians over ``--repeats`` runs after one warm-up, torch on ``--threads``.
Peak memory is the process's peak resident set growth during the runs (Linux ru_maxrss).
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vector.raster import render  # noqa: E402


def random_stars(count: int, segments: int, size: int, seed: int = 0):
    """``count`` star-shaped closed paths of ``segments`` cubic segments, pixels."""
    g = torch.Generator().manual_seed(seed)
    paths = []
    for _ in range(count):
        centre = torch.rand(2, generator=g) * size
        radius = (0.03 + 0.17 * torch.rand(1, generator=g)) * size
        angles = torch.arange(segments) * (2 * math.pi / segments)
        radii = radius * (0.5 + 0.5 * torch.rand(segments, generator=g))
        anchors = centre + torch.stack([torch.cos(angles), torch.sin(angles)], 1) * radii[:, None]
        following = torch.roll(anchors, -1, 0)
        bend = (torch.rand(segments, 2, 2, generator=g) - 0.5) * radius * 0.3
        c1 = anchors + (following - anchors) / 3 + bend[:, 0]
        c2 = anchors + (following - anchors) * 2 / 3 + bend[:, 1]
        paths.append(torch.stack([anchors, c1, c2], 1).reshape(-1, 2))
    fills = torch.rand(count, 4, generator=g)
    fills[:, 3] = 0.5 + 0.5 * fills[:, 3]
    return paths, fills


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(paths: int, segments: int, size: int, repeats: int = 5) -> dict:
    points, fills = random_stars(paths, segments, size)
    points = [p.requires_grad_() for p in points]
    fills.requires_grad_()
    target = torch.rand(size, size, 3, generator=torch.Generator().manual_seed(1))
    forward, backward = [], []
    before = peak_rss_mb()
    for run in range(repeats + 1):
        start = time.perf_counter()
        image = render(points, fills, size, size)
        loss = ((image - target) ** 2).mean()
        middle = time.perf_counter()
        loss.backward()
        end = time.perf_counter()
        if run:  # the first run warms up
            forward.append(middle - start)
            backward.append(end - middle)
    return {
        "paths": paths, "segments": segments, "size": size,
        "fwd_ms": round(1000 * statistics.median(forward), 2),
        "bwd_ms": round(1000 * statistics.median(backward), 2),
        "total_ms": round(1000 * statistics.median(f + b for f, b in zip(forward, backward)), 2),
        "peak_mb": round(max(peak_rss_mb() - before, 0.0), 1),
        "threads": torch.get_num_threads(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, nargs="*", default=[64, 128, 256])
    parser.add_argument("--segments", type=int, nargs="*", default=[4, 8])
    parser.add_argument("--size", type=int, nargs="*", default=[128, 256, 512])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", action="store_true", help="one JSON line per case, nothing else")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if not args.json:
        print(f"{'paths':>5} {'segs':>4} {'size':>4} {'fwd ms':>8} {'bwd ms':>8} {'total ms':>9} {'peak MB':>8}")
    cases = [(p, s, z) for z in args.size for s in args.segments for p in args.paths]
    if args.json or len(cases) == 1:
        for paths, segments, size in cases:
            row = measure(paths, segments, size, args.repeats)
            print(json.dumps(row) if args.json else _row(row))
        return
    # One process per case, so that each peak-memory figure is that case's own.
    for paths, segments, size in cases:
        out = subprocess.run([sys.executable, __file__, "--json", "--paths", str(paths), "--segments", str(segments),
                              "--size", str(size), "--repeats", str(args.repeats), "--threads", str(args.threads)],
                             capture_output=True, text=True, check=True).stdout
        print(_row(json.loads(out)))


def _row(row: dict) -> str:
    return (f"{row['paths']:>5} {row['segments']:>4} {row['size']:>4} {row['fwd_ms']:>8} {row['bwd_ms']:>8} "
            f"{row['total_ms']:>9} {row['peak_mb']:>8}")


if __name__ == "__main__":
    main()

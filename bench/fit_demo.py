"""Fit random closed paths to a photo with Adam; print MSE and seconds.

    python bench/fit_demo.py --paths 128 --steps 100 --size 224

The target is skimage's ``chelsea`` fitted to ``--size`` px (long side). Paths start as
random 4-segment circles (radius 4-16 % of the canvas) in the target's colour at their
centre, larger ones behind; points and RGBA fills are optimised on the MSE with Adam.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stages.load import fit_canvas  # noqa: E402
from vector.geometry import circle_points  # noqa: E402
from vector.raster import render  # noqa: E402


def fit(target: torch.Tensor, paths: int, steps: int, seed: int = 0, lr_points: float = 1.0, lr_colours: float = 0.01):
    height, width = target.shape[:2]
    rng = np.random.default_rng(seed)
    radii = np.sort(rng.uniform(0.04, 0.16, paths))[::-1] * max(width, height)
    centres = rng.uniform([0, 0], [width, height], (paths, 2))
    points = [circle_points(x, y, r).requires_grad_() for (x, y), r in zip(centres, radii)]
    rows = np.clip(centres[:, 1].astype(int), 0, height - 1)
    cols = np.clip(centres[:, 0].astype(int), 0, width - 1)
    fills = torch.cat([target[rows, cols], torch.ones(paths, 1)], 1).requires_grad_()
    background = target.mean((0, 1))
    optimizer = torch.optim.Adam([{"params": points, "lr": lr_points}, {"params": [fills], "lr": lr_colours}],
                                 betas=(0.9, 0.9), eps=1e-6)
    start = time.perf_counter()
    for _ in range(steps):
        optimizer.zero_grad()
        loss = ((render(points, fills, width, height, background) - target) ** 2).mean()
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            fills.clamp_(0.0, 1.0)
    seconds = time.perf_counter() - start
    with torch.no_grad():
        mse = float(((render(points, fills, width, height, background) - target) ** 2).mean())
    return mse, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=128)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from skimage import data

    target = torch.from_numpy(fit_canvas(data.chelsea() / 255.0, args.size)).float()
    mse, seconds = fit(target, args.paths, args.steps, args.seed)
    print(json.dumps({"paths": args.paths, "steps": args.steps, "size": list(target.shape[:2]),
                      "mse": round(mse, 5), "seconds": round(seconds, 2)}))


if __name__ == "__main__":
    main()

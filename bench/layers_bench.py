"""Time the layering step (``stages.layer_masks.LayerMasks``) on flat artwork, with and
without ``join_hidden``, where the join's cost grows with the shapes of one colour:

    python bench/layers_bench.py                  # a tiled pattern at 512 and 1024 px, and data/'s robot
    python bench/layers_bench.py --tiles 4 8 16   # tiles per side of the pattern

Prints seconds per call (the median of ``--repeat`` calls) for each case and setting. The
pattern is a dark board with tiles of one colour on it: every pair of tiles is a candidate
for joining, and none joins.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def pattern(size: int, tiles: int) -> np.ndarray:
    """A ``size`` px square RGB image in [0, 1]: white, a dark board, ``tiles`` x ``tiles`` yellow tiles."""
    image = np.ones((size, size, 3), np.float32)
    image[16:size - 16, 16:size - 16] = (0.1, 0.1, 0.1)
    step = (size - 40) // tiles
    for i in range(tiles):
        for j in range(tiles):
            image[24 + i * step:14 + (i + 1) * step, 24 + j * step:14 + (j + 1) * step] = (1.0, 0.8, 0.3)
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="*", type=int, default=[512, 1024])
    parser.add_argument("--tiles", nargs="*", type=int, default=[8, 16])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from PIL import Image

    from stages.layer_masks import LayerMasks
    from stages.segment import FlatSegmenter
    from stages.simplify import RegionSimplifier

    cases = {f"pattern {s} px, {t}x{t} tiles": pattern(s, t) for s in args.sizes for t in args.tiles}
    robot = np.asarray(Image.open(REPO / "data" / "robot.png").convert("RGB"), np.float32) / 255
    cases["robot 512 px, its region levels"] = robot
    print("| case | masks | join_hidden=false (s) | join_hidden=true (s) |")
    print("|---|---|---|---|")
    for name, image in cases.items():
        levels = RegionSimplifier().run(image={"image": image}) if name.startswith("robot") else None
        segmenter = FlatSegmenter(min_area=100, min_radius=2.0)
        masks = segmenter.run(levels=levels) if levels is not None else segmenter.run(image={"image": image})
        row = []
        for join in (False, True):
            stage = LayerMasks(plain_background=0.1, same_colour=0.1, rim_radius=6.0, behind_outline=2.0, join_hidden=join)
            times = []
            for _ in range(args.repeat):
                start = time.perf_counter()
                stage.run(masks=masks, image={"image": image})
                times.append(time.perf_counter() - start)
            row.append(f"{statistics.median(times):.3f}")
        print(f"| {name} | {len(masks['mask_level'])} | {row[0]} | {row[1]} |")


if __name__ == "__main__":
    main()

"""Resolution-independent quality: the same image and path count optimised at two canvas
sizes, both SVGs compared with the input at the smaller size.

The small-size input is the image area-averaged down (``stages.load.fit_canvas``), so each
SVG is drawn the same way: by resvg at the larger size, then area-averaged to the smaller
one. The source SVG of a flat image scores 0 so. Drawn by resvg at the small size
directly (the ``direct`` columns) it does not (robot: 0.00006, more than a good result's
error), since resvg's anti-aliasing at 256 px is not the area average of its drawing at
512; that measure favours a large canvas optimised with blurred edges.

    python bench/resolution_bench.py                         # 7 images, 128 paths, 256 vs 512 px
    python bench/resolution_bench.py --images robot --sizes 256 512 --paths 64

A ratio above 1 means the larger canvas gives the worse picture at the small size. Also
prints how many paths each run kept (fewer than asked: the run found nothing left to place).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from pipeline_bench import IMAGES, REPO, split_images  # the same development images

sys.path.insert(0, str(REPO))


def main() -> None:
    from stages.load import decode, fit_canvas
    from stages.objects import draw_svg

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", nargs="*", default=IMAGES)
    parser.add_argument("--paths", type=int, default=128)
    parser.add_argument("--sizes", nargs=2, type=int, default=[256, 512], metavar=("SMALL", "LARGE"))
    parser.add_argument("--json", help="also write the rows to this file")
    parser.add_argument("overrides", nargs="*", help="extra config overrides, key=value")
    args = parser.parse_args()
    args.images, args.overrides = split_images(args.images, args.overrides)
    small, large = args.sizes
    rows = []
    print(f"| image | MSE {small} px run | MSE {large} px run | ratio | direct {small} | direct {large} | direct ratio "
          f"| paths {small} | paths {large} |")
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        env = dict(os.environ, LAYERVEC_CACHE_DIR=str(Path(scratch) / "cache"))
        for image in args.images:
            source = REPO / "data" / f"{image}.png"
            decoded = decode(source)
            target = fit_canvas(decoded, small).astype(np.float64)
            drawn_height, drawn_width = fit_canvas(decoded, large).shape[:2]
            row = {"image": image}
            for size in (small, large):
                out = Path(scratch) / f"{image}-{size}"
                subprocess.run([sys.executable, str(REPO / "run.py"), f"input={source}", f"num_paths={args.paths}",
                                f"canvas.size={size}", f"hydra.run.dir={out}", *args.overrides],
                               env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                svg = (out / "final.svg").read_text()
                drawn = cv2.resize(draw_svg(svg, drawn_width, drawn_height).astype(np.float32),
                                   (target.shape[1], target.shape[0]), interpolation=cv2.INTER_AREA)
                row[f"mse_{size}"] = float(np.mean((drawn - target) ** 2))
                row[f"direct_{size}"] = float(np.mean((draw_svg(svg, target.shape[1], target.shape[0]) - target) ** 2))
                row[f"paths_{size}"] = json.loads((out / "metrics.json").read_text())["num_paths"]
            row["ratio"] = row[f"mse_{large}"] / row[f"mse_{small}"]
            row["direct_ratio"] = row[f"direct_{large}"] / row[f"direct_{small}"]
            rows.append(row)
            print(f"| {image} | {row[f'mse_{small}']:.6f} | {row[f'mse_{large}']:.6f} | {row['ratio']:.2f} | "
                  f"{row[f'direct_{small}']:.6f} | {row[f'direct_{large}']:.6f} | {row['direct_ratio']:.2f} | "
                  f"{row[f'paths_{small}']} | {row[f'paths_{large}']} |", flush=True)
    ratios = np.array([r["ratio"] for r in rows])
    print(f"\nratio: mean {ratios.mean():.2f}, worst {ratios.max():.2f}; "
          f"{int((ratios <= 1.0).sum())} of {len(rows)} images at least as good at {large} px; "
          f"direct: worst {max(r['direct_ratio'] for r in rows):.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

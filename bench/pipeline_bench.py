"""The whole method on the development set: seconds per stage, peak memory, quality.

    python bench/pipeline_bench.py                          # 7 images x 64/128/256 paths, 256 px
    python bench/pipeline_bench.py --images robot --paths 128 --size 256

Every case runs ``python run.py`` twice in a fresh process: cold (an empty cache of its
own) and again fully cached. Peak memory is the cold process's maximum resident set.
Prints a markdown table; ``--json FILE`` also writes every row.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
IMAGES = ["astronaut", "chelsea", "coffee", "robot", "butterfly", "icecream", "house"]
STAGES = ["load", "simplify", "segment", "layer_masks", "init_paths", "structure", "color", "refit", "visual", "export"]


def split_images(images: list[str], overrides: list[str], folder: Path = REPO / "data",
                 suffixes: tuple[str, ...] = (".png",)) -> tuple[list[str], list[str]]:
    """(image names, config overrides) of a bench's command line. ``--images`` takes every
    word after it, so a key=value there is an override; a name with no file of ``suffixes``
    in ``folder`` ends the bench with one line and status 2, before anything runs."""
    names = [n for n in images if "=" not in n]
    missing = [n for n in names if not any((folder / f"{n}{suffix}").is_file() for suffix in suffixes)]
    if missing:
        print(f"error: no image {', '.join(missing)} in {folder} (names without {' or '.join(suffixes)})",
              file=sys.stderr)
        sys.exit(2)
    return names, [*overrides, *(n for n in images if "=" in n)]


def timed_run(arguments: list[str], cache: Path) -> tuple[float, float, int]:
    """Run ``run.py`` with ``arguments``; return (wall seconds, peak RSS MB, exit status)."""
    env = dict(os.environ, LAYERVEC_CACHE_DIR=str(cache))
    start = time.perf_counter()
    process = subprocess.Popen([sys.executable, str(REPO / "run.py"), *arguments], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return time.perf_counter() - start, usage.ru_maxrss / 1024.0, process.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", nargs="*", default=IMAGES)
    parser.add_argument("--paths", nargs="*", type=int, default=[64, 128, 256])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--json", help="also write the rows to this file")
    parser.add_argument("overrides", nargs="*", help="extra config overrides, key=value")
    args = parser.parse_args()
    args.images, args.overrides = split_images(args.images, args.overrides)
    rows = []
    print("| image | N | " + " | ".join(STAGES) + " | visual steps | ms/step | cold s | cached s | peak MB | MSE | SVG MSE | PSNR | SSIM | VeC | paths |")
    print("|" + "---|" * (len(STAGES) + 12))
    with tempfile.TemporaryDirectory() as scratch:
        for paths in args.paths:
            for image in args.images:
                cache = Path(scratch) / f"cache-{image}-{paths}"
                out = Path(scratch) / f"run-{image}-{paths}"
                arguments = [f"input={REPO / 'data' / (image + '.png')}", f"num_paths={paths}",
                             f"canvas.size={args.size}", f"hydra.run.dir={out}", *args.overrides]
                cold, peak, status = timed_run(arguments, cache)
                if status != 0:
                    print(f"| {image} | {paths} | failed with status {status} |")
                    continue
                seconds = json.loads((out / "metrics.json").read_text())["seconds"]
                cached, _, _ = timed_run(arguments, cache)
                metrics = json.loads((out / "metrics.json").read_text())
                # Stage II's steps (fidelity and clean-up) and the mean cost of one, clean-ups and
                # path placement included.
                steps = sum(r.get("steps", 0) + r.get("cleanup_steps", 0) for r in metrics.get("visual_rounds", []))
                per_step = 1000.0 * seconds.get("visual", 0.0) / steps if steps else float("nan")
                row = {"image": image, "num_paths": paths, "stage_seconds": {s: seconds.get(s) for s in STAGES},
                       "cold_s": round(cold, 2), "cached_s": round(cached, 2), "peak_mb": round(peak, 1),
                       "mse": metrics["mse"], "svg_mse": metrics["svg_mse"], "psnr": metrics["psnr"], "ssim": metrics["ssim"],
                       "vec": metrics.get("vec"), "paths": metrics["num_paths"], "visual_steps": steps,
                       "visual_ms_per_step": round(per_step, 2)}
                rows.append(row)
                stage_cells = " | ".join(f"{seconds.get(s, 0):.2f}" for s in STAGES)
                vec = f"{row['vec']:.3f}" if isinstance(row["vec"], (int, float)) else "-"
                print(f"| {image} | {paths} | {stage_cells} | {steps} | {per_step:.1f} | {row['cold_s']:.1f} | {row['cached_s']:.2f} | "
                      f"{row['peak_mb']:.0f} | {row['mse']:.5f} | {row['svg_mse']:.5f} | {row['psnr']:.2f} | {row['ssim']:.3f} | {vec} | {row['paths']} |",
                      flush=True)
    for paths in args.paths:
        chosen = [r for r in rows if r["num_paths"] == paths]
        if chosen:
            mean = lambda key: sum(r[key] for r in chosen) / len(chosen)  # noqa: E731
            vecs = [r["vec"] for r in chosen if isinstance(r["vec"], (int, float))]
            print(f"mean of {len(chosen)} images at {paths} paths: cold {mean('cold_s'):.1f} s, cached "
                  f"{mean('cached_s'):.2f} s, peak {max(r['peak_mb'] for r in chosen):.0f} MB, MSE {mean('mse'):.5f}, "
                  f"SVG MSE {mean('svg_mse'):.5f}, VeC {sum(vecs) / max(1, len(vecs)):.3f}, Stage II {mean('visual_ms_per_step'):.1f} ms/step")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

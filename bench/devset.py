"""Run the method on the development set and print one row of figures per image.

    python bench/devset.py                          # canvas.size=256, default config
    python bench/devset.py num_paths=64 segmenter=hierarchical --out /tmp/devset

Any argument of the form key=value is a config override. Every image gets its run folder
under ``--out``; the cache is the usual one, so a second call only re-reports.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

IMAGES = ["astronaut", "chelsea", "coffee", "robot", "butterfly", "icecream", "house"]
COLUMNS = ["num_masks", "structure_layers", "structure_paths", "structure_iou_before", "structure_iou_after"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", help="config overrides, key=value")
    parser.add_argument("--out", default="/tmp/layervec-devset", help="parent of the run folders")
    parser.add_argument("--images", nargs="*", default=IMAGES)
    args = parser.parse_args()
    from layervec.api import compose
    from layervec.app import execute

    overrides = ["canvas.size=256", *args.overrides]
    rows = []
    for name in args.images:
        cfg = compose([f"input={REPO / 'data' / (name + '.png')}", *overrides])
        metrics = execute(cfg, Path(args.out) / name)
        rows.append((name, metrics))
    stages = [k for k in rows[0][1]["seconds"] if k not in ("total", "this_run")]
    columns = [c for c in COLUMNS + ["mse", "psnr", "num_paths"] if c in rows[0][1]]
    print("| image | " + " | ".join(columns) + " | " + " | ".join(f"{s} s" for s in stages) + " | total s |")
    print("|" + "---|" * (len(columns) + len(stages) + 2))
    for name, metrics in rows:
        values = [metrics[c] for c in columns] + [metrics["seconds"][s] for s in stages] + [metrics["seconds"]["total"]]
        print(f"| {name} | " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in values) + " |")
    (Path(args.out) / "devset.json").write_text(json.dumps(dict(rows), indent=1))


if __name__ == "__main__":
    main()

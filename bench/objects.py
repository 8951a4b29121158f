"""The layered result judged against true objects, on every development image with an SVG source.

    python bench/objects.py                          # 256 px, 128 paths: layered, LIVE, VTracer
    python bench/objects.py --methods layered live sglive        # SGLIVE too
    python bench/objects.py --methods layered -- init_paths.structure_fraction=0.5
    python bench/objects.py --paths 64 128 256 --methods layered   # does a larger budget help?
    python bench/objects.py --methods layered --data DIR          # a held-out set: DIR/*.svg (or PNG renders beside them)
    python bench/objects.py --methods layered live --seeds 0 1 2  # means over seeds (run folders <method>_<N>_s<seed>)
    python bench/objects.py --references coarse nested        # VeC against the input's segmentations too

For each image and method it runs the method with ``evaluation/segmenter=svg`` (the image's
own SVG objects) and prints one row per run and the means per method: MSE, ``zoom_mse``
(the SVG against its source, both drawn at 4x the canvas: edges and specks the canvas'
pixels hide), ``page_mse`` (the two drawn over a blue page instead of white: a
transparent source's background left out, its white parts drawn), VeC against the
objects, one-click selection (edit_iou, select_iou, select_precision), the first 25 % of
the paths and the structure alone (lod), background repaints, specks (paths drawn on fewer than 4 px at 256), paths and seconds. Then the
issue's targets, each with the figure it compares. Run folders go under ``--out``; the
cache is the usual one, so a second call only re-reports.

It also prints VeC of each source SVG itself, its top-level elements taken as the paths:
what a drawing whose paths are exactly the objects scores. A shape behind the objects in
front of it (a face behind its eyes) interacts with them and lies in none, so this is far
below 1 and a result made of many small paths can score above it. VeC's misses are
counted by kind (``stages.evaluate.vec_misses``) for every method and for the sources.

``--references`` scores every run's VeC against other reference masks as well (the
``evaluation/segmenter`` options: ``coarse``, the default Felzenszwalb partition of the
input, ``nested``, ``sam``): only the evaluation is computed again, in run folders
``<run>_<reference>``. The ratio to LIVE's VeC is printed for each.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

METHODS = {
    "layered": ["method=layered"],
    "live": ["method=live"],
    "sglive": ["method=sglive"],
    "vtracer": ["method=vtracer"],
    "vtracer_compact": ["method=vtracer", "baselines.vtracer.filter_speckle=16", "baselines.vtracer.layer_difference=32"],
}
FIGURES = ["mse", "svg_mse", "zoom_mse", "page_mse", "vec", "vec_without_specks", "edit_iou", "select_iou", "select_precision", "lod_mse_25", "lod_mse_50", "structure_mse",
           "background_repaints", "specks", "num_paths"]
ZOOM = 4  # zoom_mse: the SVG and its source drawn at this many times the canvas
PAGE = (0.2, 0.4, 0.8)  # page_mse: the SVG and its source drawn over a page of this colour


def vector_images(folder: Path) -> dict[str, Path]:
    """The vector images of ``folder``, by name: the input to run for each SVG source there,
    the PNG of its name beside it (a render) or else the SVG itself."""
    return {p.stem: p.with_suffix(".png") if p.with_suffix(".png").is_file() else p
            for p in sorted(folder.glob("*.svg"))}


def source_vec(svg_text: str, width: int, height: int, inside: float, touch: float,
               min_share: float) -> tuple[float, dict]:
    """VeC of a source SVG's own top-level elements as paths, against themselves as the
    objects (those of at least ``min_share`` of the canvas), as ``Evaluate`` scores a
    result, and its misses by kind (``vec_misses``)."""
    import numpy as np

    from stages.evaluate import interactions, vec_misses, vector_compactness
    from stages.objects import object_masks

    masks = object_masks(svg_text, width, height)
    objects = masks[masks.reshape(len(masks), -1).mean(1) >= min_share]
    counted = interactions(masks, objects, inside, touch)
    return float(np.nanmean(vector_compactness(masks, objects, counted=counted))), vec_misses(masks, objects, counted=counted)


def source_mse(svg_text: str, source_text: str, width: int, height: int, factor: int = 1,
               page=(1.0, 1.0, 1.0)) -> float:
    """MSE of an SVG of a ``width`` x ``height`` px canvas against its source SVG, both drawn
    by resvg at ``factor`` times that size over a page of colour ``page`` (RGB in [0, 1]).
    ``zoom_mse`` (factor ``ZOOM``): what the canvas' pixels cannot show, edges placed
    between them and specks that mend one of them. ``page_mse`` (page ``PAGE``): what a
    transparent source's SVG shows placed on a coloured page, where a shape of the
    background's colour left undrawn lets the page through and a background drawn opaque
    hides it."""
    from stages.evaluate import mse
    from stages.objects import draw_svg

    size = factor * width, factor * height
    return round(mse(draw_svg(svg_text, *size, page), draw_svg(source_text, *size, page)), 7)


def mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def show(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.5f}" if abs(value) < 0.01 else f"{value:.3f}"
    return str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", help="config overrides for the layered method, key=value")
    parser.add_argument("--every", nargs="*", default=[], metavar="KEY=VALUE",
                        help="config overrides for every method (polish.iterations=100)")
    parser.add_argument("--out", default="/tmp/layervec-objects", help="parent of the run folders")
    parser.add_argument("--data", type=Path, default=REPO / "data", help="folder of SVG sources (each run as it is, or as the PNG of its name beside it)")
    parser.add_argument("--images", nargs="*", default=None, help="default: every SVG of --data")
    parser.add_argument("--methods", nargs="*", default=["layered", "live", "vtracer", "vtracer_compact"], choices=list(METHODS))
    parser.add_argument("--paths", nargs="*", type=int, default=[128])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--seeds", nargs="*", type=int, default=[0],
                        help="seeds to run every method with; the means are taken over images and seeds")
    parser.add_argument("--references", nargs="*", default=["coarse"],
                        help="other VeC reference masks (evaluation/segmenter=...) to score every run against")
    args = parser.parse_args()
    from layervec.api import compose
    from layervec.app import execute
    folder = args.data.expanduser().absolute()
    images = vector_images(folder)
    if args.images:
        from pipeline_bench import split_images

        asked, args.overrides = split_images(args.images, args.overrides, folder, (".png", ".svg"))
        unsourced = [n for n in asked if n not in images]
        images = {n: images[n] for n in asked if n in images}
        if unsourced:
            print(f"error: no SVG source beside {', '.join(unsourced)} in {folder}: its true objects are unknown",
                  file=sys.stderr)
            sys.exit(2)
    if not images:
        print(f"error: no SVG source in {folder} (an SVG, or a PNG with its SVG source beside it)", file=sys.stderr)
        sys.exit(2)
    results: dict[tuple, dict] = {}
    vec_against: dict[tuple, float] = {}  # (reference, method, paths, seed, name) -> VeC
    seeded = args.seeds != [0]
    for method in args.methods:
        for paths in args.paths:
            for seed in args.seeds:
                for name in images:
                    overrides = [f"input={images[name]}", f"canvas.size={args.size}", f"num_paths={paths}",
                                 "evaluation/segmenter=svg", f"seed={seed}", *METHODS[method], *args.every]
                    if method == "layered":
                        overrides += args.overrides
                    cfg = compose(overrides)
                    run = f"{method}_{paths}_s{seed}" if seeded else f"{method}_{paths}"
                    folder_of_run = Path(args.out) / run / name
                    metrics = results[(method, paths, seed, name)] = execute(cfg, folder_of_run)
                    svg = (folder_of_run / "final.svg").read_text(encoding="utf-8")
                    source = (folder / f"{name}.svg").read_text(encoding="utf-8")
                    size = metrics["canvas"]["width"], metrics["canvas"]["height"]
                    metrics["zoom_mse"] = source_mse(svg, source, *size, factor=ZOOM)
                    metrics["page_mse"] = source_mse(svg, source, *size, page=PAGE)
                    for reference in args.references:
                        other = compose([*overrides, f"evaluation/segmenter={reference}"])
                        vec_against[(reference, method, paths, seed, name)] = execute(
                            other, Path(args.out) / f"{run}_{reference}" / name)["vec"]
    print("| method | N | seed | image | " + " | ".join(FIGURES) + " | seconds |")
    print("|" + "---|" * (len(FIGURES) + 5))
    for (method, paths, seed, name), metrics in results.items():
        print(f"| {method} | {paths} | {seed} | {name} | " + " | ".join(show(metrics.get(k)) for k in FIGURES)
              + f" | {metrics['seconds']['total']:.1f} |")
    print()
    def runs(method: str, paths: int, seeds=args.seeds) -> list[dict]:
        return [m for (me, p, seed, _), m in results.items() if me == method and p == paths and seed in seeds]

    print("| method | N | runs | " + " | ".join(FIGURES) + " | seconds |")
    print("|" + "---|" * (len(FIGURES) + 4))
    means = {}
    for method in args.methods:
        for paths in args.paths:
            rows = runs(method, paths)
            means[(method, paths)] = {k: mean([r.get(k) for r in rows]) for k in FIGURES}
            seconds = mean([r["seconds"]["total"] for r in rows])
            print(f"| {method} | {paths} | {len(rows)} | " + " | ".join(show(means[(method, paths)][k]) for k in FIGURES)
                  + f" | {seconds:.1f} |")
    if seeded:
        print("\nVeC per seed (" + ", ".join(map(str, args.seeds)) + "):")
        for method in args.methods:
            for paths in args.paths:
                per_seed = [mean([m["vec"] for m in runs(method, paths, [seed])]) for seed in args.seeds]
                print(f"  {method} {paths}: " + " / ".join(show(v) for v in per_seed))
    def against(reference: str, method: str, paths: int) -> float | None:
        """Mean VeC of a method's runs scored against other reference masks."""
        return mean([v for (r, me, p, _, _), v in vec_against.items() if (r, me, p) == (reference, method, paths)])

    if args.references:
        print("\nVeC against other reference masks (the same runs; means over images and seeds):")
        print("| method | N | " + " | ".join(args.references) + " |")
        print("|" + "---|" * (len(args.references) + 2))
        for method in args.methods:
            for paths in args.paths:
                print(f"| {method} | {paths} | " + " | ".join(show(against(reference, method, paths))
                                                             for reference in args.references) + " |")
    from stages.load import LoadImage

    evaluation, truth, truth_misses = cfg.evaluation.metrics, [], []
    for name, path in images.items():
        height, width = LoadImage(str(path), args.size).run()["image"].shape[:2]
        vec, misses = source_vec((folder / f"{name}.svg").read_text(encoding="utf-8"), width, height,
                                 evaluation.vec_inside, evaluation.vec_touch, evaluation.vec_min_share)
        truth.append(vec)
        truth_misses.append(misses)
    print(f"\nVeC of the source SVGs themselves (their objects as the paths): {show(mean(truth))} ("
          + ", ".join(f"{name} {value:.2f}" for name, value in zip(images, truth)) + ")")
    print("\nVeC's misses per image by kind (stages.evaluate.vec_misses): a path across the objects' borders, "
          "one lying in another object that overlaps this one, a sliver of a few pixels")
    print("| method | N | across | overlap | sliver |")
    print("|---|---|---|---|---|")
    kinds = ("across", "overlap", "sliver")
    for method in args.methods:
        for paths in args.paths:
            rows = [m["vec_misses"] for m in runs(method, paths)]
            print(f"| {method} | {paths} | " + " | ".join(f"{mean([r[k] for r in rows]):.1f}" for k in kinds) + " |")
    print("| source SVG | - | " + " | ".join(f"{mean([r[k] for r in truth_misses]):.1f}" for k in kinds) + " |")
    if "layered" in args.methods and 128 in args.paths:
        ours = means[("layered", 128)]
        print(f"\nTargets (layered, N=128{', means over seeds ' + ' '.join(map(str, args.seeds)) if seeded else ''}):")
        print(f"  edit_iou >= 0.85: {show(ours['edit_iou'])}; select_iou >= 0.70: {show(ours['select_iou'])}; "
              f"select_precision >= 0.90: {show(ours['select_precision'])}; VeC >= 0.80: {show(ours['vec'])}")
        if ("live", 128) in means:
            live = means[("live", 128)]
            print(f"  VeC >= 1.3 x LIVE's ({show(live['vec'])}): {show(ours['vec'])} ({ours['vec'] / live['vec']:.3f} x); "
                  f"lod_mse_25 <= LIVE's ({show(live['lod_mse_25'])}): {show(ours['lod_mse_25'])}")
            for reference in args.references:
                ratio = [against(reference, method, 128) for method in ("layered", "live")]
                if None not in ratio:
                    print(f"  ... against the {reference} reference masks: {show(ratio[0])} against LIVE's "
                          f"{show(ratio[1])} ({ratio[0] / ratio[1]:.3f} x)")
        if ("sglive", 128) in means:
            sglive = means[("sglive", 128)]
            print(f"  (no target) VeC against SGLIVE's ({show(sglive['vec'])}): {ours['vec'] / sglive['vec']:.3f} x; "
                  f"MSE {show(ours['mse'])} against {show(sglive['mse'])}")
        if ("vtracer", 128) in means:
            print(f"  lod_mse_25 <= 0.5 x VTracer's ({show(means[('vtracer', 128)]['lod_mse_25'])}): {show(ours['lod_mse_25'])}")
        if ("vtracer_compact", 128) in means:
            print(f"  structure alone <= VTracer compact's MSE ({show(means[('vtracer_compact', 128)]['mse'])}): "
                  f"{show(ours['structure_mse'])}")
        print(f"  background repaints <= 2 per image: mean {show(ours['background_repaints'])}, max "
              f"{max((m.get('background_repaints') or 0) for m in runs('layered', 128))}")
    if "layered" in args.methods and len(args.paths) > 1:
        worse = [f"{name} (seed {seed})" if seeded else name for seed in args.seeds for name in images
                 if any(results[("layered", b, seed, name)]["mse"] > results[("layered", a, seed, name)]["mse"]
                        for a, b in zip(args.paths, args.paths[1:]))]
        print(f"\nImages whose MSE rises with more paths ({' -> '.join(map(str, args.paths))}): {worse or 'none'}")
    (Path(args.out) / "objects.json").write_text(json.dumps({" ".join(map(str, k)): v for k, v in results.items()}, indent=1))


if __name__ == "__main__":
    from pipeline import UserError

    try:
        main()
    except UserError as error:  # an image or override the pipeline refuses: one line, as the CLI says it
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)

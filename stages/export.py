"""Step 8: the layered SVG, its render and the figures of the result.

The SVG holds the structure layers back to front, then the visual layer, each layer a
group. ``final.png`` is the SVG as written (8-bit colours, 4-decimal points) read back and
rendered by the project's rasterizer; MSE, PSNR and SSIM compare it with the input canvas.
Output artifact: ``final.svg``, ``final`` (H, W, 3), ``upto`` (L, H, W, 3) renders of the
accumulated layers, and the figures.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pipeline import Stage
from stages.images import save_png

# torch and the vector core are imported where they are used: a fully cached run never needs them.


def image_metrics(result: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """MSE, PSNR (dB, peak 1) and SSIM of two (H, W, 3) images in [0, 1]."""
    from skimage.metrics import structural_similarity

    mse = float(np.mean((result.astype(np.float64) - target) ** 2))
    psnr = 10 * math.log10(1.0 / mse) if mse > 0 else float("inf")
    side = min(result.shape[:2])
    window = min(7, side if side % 2 else side - 1)
    ssim = float(structural_similarity(result, target, channel_axis=-1, data_range=1.0, win_size=window))
    return {"mse": round(mse, 6), "psnr": round(psnr, 3) if math.isfinite(psnr) else 99.0, "ssim": round(ssim, 4)}


def run_lengths(values: np.ndarray) -> list[int]:
    """``values`` (any shape, integers) flattened row by row as [value, count, value, count, ...]."""
    flat = np.asarray(values).ravel()
    if not flat.size:
        return []
    starts = np.flatnonzero(np.r_[True, flat[1:] != flat[:-1]])
    counts = np.diff(np.r_[starts, flat.size])
    return np.stack([flat[starts], counts], 1).ravel().tolist()


def layers_page(paths_upto: list[int], svg: str | None = None, objects: dict | None = None) -> str:
    """A self-contained page (no network; only the PNGs beside it) with the input, the final
    render and a slider that adds the layers one by one, with the path count at each step.

    With ``svg`` (the final SVG's text) and ``objects`` (``labels``: (H, W) int, each
    canvas pixel's object or -1; ``paths``: each object's path ids, as
    ``vector.edit.object_map`` finds them; ``same_fill``: each object's ids with those of
    every object of its fill, ``vector.edit.same_fill``), the page also shows the SVG
    itself: a click recolours the object under the pointer, as ``edit.py recolor --at``
    (``--same-fill``, with the box ticked) would select it."""
    frames = [f"layers/upto_{j}.png" for j in range(len(paths_upto))]
    last = len(frames) - 1
    picker = ""
    if svg is not None and objects is not None:
        height, width = objects["labels"].shape
        inline = svg.split("?>", 1)[1] if svg.startswith("<?xml") else svg
        picker = f"""<h2>Objects</h2>
<p>Click a shape: the paths of its object (what <code>edit.py select --at</code> gives there) turn by the hue below.
A click where no path is drawn puts every colour back.</p>
<figure><div id="drawing">{inline}</div>
<figcaption><input id="hue" type="range" min="0" max="359" step="1" value="180" aria-label="hue"><br>
<label><input id="samefill" type="checkbox"> every object of its fill (<code>--same-fill</code>)</label><br>
<span id="picked">no object picked</span></figcaption></figure>
<script>
const canvas = [{width}, {height}];
const runs = {json.dumps(run_lengths(objects["labels"]))};
const objects = {json.dumps(objects["paths"])};
const sameFill = {json.dumps(objects["same_fill"])};
const labels = new Int32Array(canvas[0] * canvas[1]);
for (let i = 0, start = 0; i < runs.length; i += 2) {{ labels.fill(runs[i], start, start + runs[i + 1]); start += runs[i + 1]; }}
const drawing = document.querySelector("#drawing svg");
// Sized by the canvas, so that a pointer's place maps onto the canvas pixels exactly.
drawing.style.width = "320px"; drawing.style.height = (320 * canvas[1] / canvas[0]) + "px";
drawing.style.outline = "1px solid #ccc";
let picked = -1, at = "";
const original = new Map();
function rotated(hex, degrees) {{
  const c = [1, 3, 5].map(i => parseInt(hex.slice(i, i + 2), 16) / 255);
  const max = Math.max(...c), min = Math.min(...c), l = (max + min) / 2, d = max - min;
  let h = 0, s = 0;
  if (d > 0) {{
    s = d / (1 - Math.abs(2 * l - 1));
    h = max === c[0] ? ((c[1] - c[2]) / d + 6) % 6 : max === c[1] ? (c[2] - c[0]) / d + 2 : (c[0] - c[1]) / d + 4;
  }}
  h = (h * 60 + degrees) % 360;
  const k = n => (n + h / 30) % 12, a = s * Math.min(l, 1 - l);
  const f = n => l - a * Math.max(-1, Math.min(k(n) - 3, 9 - k(n), 1));
  return "#" + [0, 8, 4].map(n => Math.round(f(n) * 255).toString(16).padStart(2, "0")).join("");
}}
function chosen() {{ return (document.getElementById("samefill").checked ? sameFill : objects)[picked]; }}
function paint() {{
  for (const [element, fill] of original) element.setAttribute("fill", fill);
  original.clear();
  document.getElementById("picked").textContent =
    picked < 0 ? "no object picked" : "object of " + chosen().length + " paths at " + at;
  if (picked < 0) return;
  const degrees = Number(document.getElementById("hue").value);
  for (const id of chosen()) {{
    const element = document.getElementById(id);
    if (!element) continue;
    original.set(element, element.getAttribute("fill"));
    element.setAttribute("fill", rotated(element.getAttribute("fill"), degrees));
  }}
}}
drawing.addEventListener("click", event => {{
  const box = drawing.getBoundingClientRect();
  const column = Math.min(canvas[0] - 1, Math.floor((event.clientX - box.left) / box.width * canvas[0]));
  const row = Math.min(canvas[1] - 1, Math.floor((event.clientY - box.top) / box.height * canvas[1]));
  picked = labels[row * canvas[0] + column];
  at = "(" + column + ", " + row + ")";
  paint();
}});
document.getElementById("hue").addEventListener("input", paint);
document.getElementById("samefill").addEventListener("change", paint);
</script>
"""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>layers</title>
<style>
body {{ font-family: sans-serif; margin: 1em; }}
figure {{ display: inline-block; margin: 0 1em 1em 0; text-align: center; }}
img {{ width: 320px; image-rendering: pixelated; border: 1px solid #ccc; }}
input[type=range] {{ width: 320px; }}
</style>
</head>
<body>
<h1>Layers</h1>
<figure><img src="input.png" alt="input"><figcaption>input</figcaption></figure>
<figure><img src="final.png" alt="final render"><figcaption>final: {paths_upto[-1] if paths_upto else 0} paths</figcaption></figure>
<figure><img id="frame" src="{frames[-1] if frames else 'final.png'}" alt="accumulated layers">
<figcaption><input id="slider" type="range" min="0" max="{max(last, 0)}" step="1" value="{max(last, 0)}" aria-label="layers"><br>
<span id="caption"></span></figcaption></figure>
<script>
const frames = {frames!r};
const counts = {list(paths_upto)!r};
const slider = document.getElementById("slider");
function show() {{
  const j = Number(slider.value);
  document.getElementById("frame").src = frames[j];
  document.getElementById("caption").textContent =
    "layers 0-" + j + " of " + (frames.length - 1) + ": " + counts[j] + " paths";
}}
slider.addEventListener("input", show);
show();
</script>
{picker}</body>
</html>
"""


class ExportSvg(Stage):
    """``size``: the SVG's width and height: ``input``, the input's own pixels (the canvas
    stays its viewBox, so a 4000 x 3000 photo optimised at 512 px gives a 4000 x 3000 SVG),
    or ``canvas``. ``transparent``: whether the SVG leaves its background undrawn, so that
    it shows over whatever it is placed on: ``auto`` where the input is (at least
    ``stages.load.CLEAR_SHARE`` of its pixels transparent), ``true``, ``false``. The background layer
    is then left out when its colour is the one transparency was composited over (within
    ``SAME_BACKGROUND``); the render and the figures stay those over that colour."""

    VERSION = 4
    LIBRARIES = ("torch", "scikit-image")
    SAME_BACKGROUND = 0.1  # RGB distance

    def __init__(self, background=(1.0, 1.0, 1.0), fill_rule: str = "nonzero", size: str = "input",
                 transparent="auto"):
        from pipeline import UserError

        if size not in ("input", "canvas"):
            raise UserError(f"export.size must be input or canvas, got {size!r}")
        if transparent not in ("auto", True, False):
            raise UserError(f"export.transparent must be auto, true or false, got {transparent!r}")
        self.background = tuple(float(c) for c in background)
        self.fill_rule, self.size, self.transparent = fill_rule, size, transparent

    def write(self, scene, image: dict) -> tuple[str, tuple]:
        """(the SVG text of ``scene``, the background RGB in [0, 1] its picture is drawn
        over) for the input ``image`` (the load stage's artifact): at ``size``, with its
        backdrop path as the background layer, left out where ``transparent`` says."""
        from stages.load import CLEAR_SHARE
        from vector.scene import Scene
        from vector.svg import split_backdrop, to_svg

        if self.size == "input" and "source_shape" in image:
            height, width = (int(v) for v in image["source_shape"])
            scene = Scene(scene.width, scene.height, scene.paths, (width, height))  # the caller's scene stays as it is
        scene, background = split_backdrop(scene, self.background, self.fill_rule)
        clear = self.transparent is True or (self.transparent == "auto" and image.get("clear", 0.0) >= CLEAR_SHARE)
        if clear and np.linalg.norm(np.subtract(background, self.background)) <= self.SAME_BACKGROUND:
            return to_svg(scene, None, self.fill_rule), self.background
        return to_svg(scene, background, self.fill_rule), background

    def run(self, scene: dict, image: dict) -> dict:
        import torch

        from vector.edit import front_most, object_map, same_fill, selector
        from vector.raster import render_layers, render_scene, scene_masks
        from vector.scene import Scene
        from vector.svg import from_svg

        written, background = self.write(Scene.from_arrays(scene), image)
        back, _, _ = from_svg(written)
        with torch.no_grad():
            final = render_scene(back, background, self.fill_rule).numpy()
            upto = np.stack([r.numpy() for r in render_layers(back, background, self.fill_rule)] or [final])
        masks = scene_masks(back, self.fill_rule)
        front = front_most(masks)
        select = selector(back, masks=masks, front=front)  # one search per anchor, for both the objects and their fills
        labels, objects = object_map(back, masks, select=select, front=front)
        roles = [p.role for p in back.paths]
        # A plain image is its background alone: one frame, of no path.
        counts = [sum(p.layer <= layer for p in back.paths) for layer in back.layers()] or [0]
        return {
            "paths_upto": counts,
            "object_labels": labels.astype(np.int16 if len(objects) < 2 ** 15 else np.int32),
            "object_paths": [[f"path-{back.paths[k].id}" for k in chosen] for chosen in objects],
            "object_same_fill": [[f"path-{back.paths[k].id}"
                                  for k in same_fill(back, chosen, masks=masks, select=select)] for chosen in objects],
            "final.svg": written,
            "final": final.astype(np.float32),
            "upto": upto.astype(np.float32),
            **image_metrics(final, image["image"]),
            "num_paths": len(back),
            "num_layers": back.num_layers,
            "num_structure_paths": roles.count("structure"),
        }

    def report(self, artifact: dict, run_dir: Path) -> dict:
        (run_dir / "final.svg").write_text(artifact["final.svg"], encoding="utf-8")
        save_png(artifact["final"], run_dir / "final.png")
        for index, render in enumerate(artifact["upto"]):
            save_png(render, run_dir / "layers" / f"upto_{index}.png")
        objects = {"labels": artifact["object_labels"], "paths": artifact["object_paths"],
                   "same_fill": artifact["object_same_fill"]}
        (run_dir / "layers.html").write_text(layers_page(artifact["paths_upto"], artifact["final.svg"], objects),
                                             encoding="utf-8")
        return {key: artifact[key] for key in ("mse", "psnr", "ssim", "num_paths", "num_layers", "num_structure_paths")}

"""Step 9: the paper's figures for one result, the same for every method.

- MSE, PSNR, SSIM of the final render against the input canvas, and ``svg_mse``, the MSE
  of ``final.svg`` as an SVG viewer draws it (resvg, at the canvas size): the picture a
  user gets, free of this project's rasterizer;
- VeC, vector compactness: ``vec_masks`` masks drawn at random (seeded) from a
  segmentation of the input (masks of at least ``vec_min_share`` of the canvas); for each,
  the share of the paths interacting with it (more than ``vec_touch`` of the path's area
  inside it, so that anti-aliased edge slivers do not count) that lie more than
  ``vec_inside`` of their area inside it; VeC is the mean over the masks, in [0, 1];
  ``vec_misses`` counts the paths that interact but are not within, by kind;
- ``lod_mse``: the MSE of the SVG drawn with only its first 25 % and 50 % of paths in
  document order (what hiding the front layers shows), and of its structure paths alone
  (null for a scene of one role only, as the baselines' are);
- with true objects as the reference (``evaluation/segmenter=svg``): VeC over every object
  of at least ``vec_min_share`` of the canvas instead of ``vec_masks`` random ones, and
  object selection (``selection_figures``);
- ``background_repaints``: paths in front of the first that redraw the plain background;
- ``specks``: paths drawn on fewer than ``speck_area`` pixels (px at 512, scaled with the
  canvas' area; coverage >= 0.5): dots that mend a pixel or two at the canvas size and show
  as flecks when the SVG is drawn larger; ``vec_without_specks``: VeC of the other paths
  (a speck lies inside the object of its pixel, so every speck raises VeC); on flat artwork
  whose paths are a quarter specks or more, ``specks_note`` says so (and is logged);
- path, layer and contour counts and the SVG's size in bytes;
- LPIPS (VGG) and CLIP similarity only where their weights are on this machine; otherwise
  ``null`` with the reason.
"""
from __future__ import annotations

import importlib.util
import logging
import os
from pathlib import Path

import numpy as np

from pipeline import Stage, UserError, check_seed
from stages.images import length_scale
from stages.segment import is_flat, load_masks

log = logging.getLogger(__name__)
SPECK_SHARE = 0.25  # a share of specks among the paths worth a note


def interactions(path_masks: np.ndarray, masks: np.ndarray, inside: float = 0.85,
                 touch: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Which paths interact with which masks and which lie within them: boolean (P, M)
    each, for boolean ``path_masks`` (P, H, W) and ``masks`` (M, H, W). A path interacts
    with a mask when more than ``touch`` of its area lies in it (0: any shared pixel), and
    lies within it above ``inside`` of its area."""
    pixels = int(np.prod(masks.shape[1:]))
    flat = path_masks.reshape(len(path_masks), pixels)
    areas = flat.sum(1)[:, None]
    # Pixel counts in float64: exact on any canvas.
    shared = flat.astype(np.float64) @ masks.reshape(len(masks), pixels).T.astype(np.float64)
    return (shared > 0) & (shared > touch * areas), shared > inside * areas


def vector_compactness(path_masks: np.ndarray, masks: np.ndarray, inside: float = 0.85,
                       touch: float = 0.0, counted: tuple | None = None) -> list[float]:
    """VeC of each semantic mask: paths > ``inside`` within it / paths interacting with it.

    ``path_masks`` (P, H, W) and ``masks`` (M, H, W) boolean (``interactions``; ``counted``:
    what it gives for these, when the caller has it). A mask no path interacts with gives
    NaN (left out of means).
    """
    touching, within = interactions(path_masks, masks, inside, touch) if counted is None else counted
    return [float(within[t, k].mean()) if t.any() else float("nan")
            for k, t in enumerate(touching.T)]


def vec_misses(path_masks: np.ndarray, masks: np.ndarray, inside: float = 0.85, touch: float = 0.0,
               sliver_share: float = 0.003, counted: tuple | None = None) -> dict[str, int]:
    """Why VeC falls short of 1: each (path, mask) pair that interacts but is not within
    (``interactions``), by kind. ``sliver``: a path under ``sliver_share`` of the canvas (a
    few pixels mending an edge); ``overlap``: a path lying within another of the masks, so
    that the masks themselves overlap there (a shape drawn whole behind a part in front of
    it, as the sources' own elements are); ``across``: the rest, a path across the
    objects' borders. Boolean (P, H, W) and (M, H, W); ``counted`` as for
    ``vector_compactness``."""
    counts = {"sliver": 0, "overlap": 0, "across": 0}
    touching, within = interactions(path_masks, masks, inside, touch) if counted is None else counted
    pixels = int(np.prod(masks.shape[1:]))
    areas = path_masks.reshape(len(path_masks), pixels).sum(1)
    for path, mask in zip(*np.nonzero(touching & ~within)):
        if areas[path] < sliver_share * pixels:
            counts["sliver"] += 1
        elif np.delete(within[path], mask).any():
            counts["overlap"] += 1
        else:
            counts["across"] += 1
    return counts


def specks(path_masks: np.ndarray, area: float) -> np.ndarray:
    """Which of the boolean (P, H, W) path masks cover fewer than ``area`` pixels: boolean (P,)."""
    return path_masks.sum(axis=(1, 2)) < area


def mse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))


def lod_renders(scene, background, rule: str, shares=(0.25, 0.5)) -> dict[str, np.ndarray]:
    """Renders (H, W, 3) in [0, 1] of the scene cut to its first ``shares`` of paths
    (document order, at least one path), ``first_25`` ..., and of its structure paths alone,
    ``structure`` (left out for a scene made of one role only: nothing to tell apart)."""
    import torch

    from vector.raster import render_scene

    renders = {}
    with torch.no_grad():
        for share in shares:
            count = max(1, round(share * len(scene)))
            renders[f"first_{round(share * 100)}"] = render_scene(scene, background, rule, scene.paths[:count]).numpy()
        structure = [p for p in scene.paths if p.role == "structure"]
        if 0 < len(structure) < len(scene):
            renders["structure"] = render_scene(scene, background, rule, structure).numpy()
    return renders


def lod_figures(renders: dict[str, np.ndarray], target: np.ndarray) -> dict:
    """``lod_mse_25`` ... and ``structure_mse`` (None without a structure render) of ``lod_renders``."""
    figures = {f"lod_mse_{name.split('_')[1]}": round(mse(image, target), 6)
               for name, image in renders.items() if name.startswith("first_")}
    figures["structure_mse"] = round(mse(renders["structure"], target), 6) if "structure" in renders else None
    return figures


def background_repaints(scene, masks: np.ndarray, target: np.ndarray, tolerance: float = 0.1,
                        alpha: np.ndarray | None = None) -> int | None:
    """How many paths redraw the plain background in front of the background layer: paths
    of the background's colour (RGB distance <= ``tolerance``) with at least half their
    coverage (``masks``, boolean (P, H, W)) on the input's plain background (the border's
    colour connected to the border; ``alpha``: a transparent input's, as for
    ``plain_background``). A first path covering the whole canvas is the background drawn
    as a path, not a repaint. None when the input has no plain background."""
    from stages.images import draws_background_again, plain_background

    plain = plain_background(target, tolerance, alpha=alpha)
    if not plain.any():
        return None
    first = 1 if len(scene) and masks[0].all() else 0
    if len(scene) <= first:
        return 0
    fills = np.stack([p.fill.numpy() for p in scene.paths[first:]])
    return int(draws_background_again(fills, masks[first:], plain, target[plain].mean(0), tolerance).sum())


def click_point(visible: np.ndarray) -> tuple[float, float] | None:
    """The most interior pixel of a mask (maximum of its distance transform, the canvas
    border counting as outside), as (x, y) at the pixel's centre; None for an empty mask."""
    from scipy import ndimage

    if not visible.any():
        return None
    distance = ndimage.distance_transform_edt(np.pad(visible, 1))[1:-1, 1:-1]
    row, column = np.unravel_index(int(np.argmax(distance)), distance.shape)
    return column + 0.5, row + 0.5


def selection_figures(scene, objects: np.ndarray, visible: np.ndarray, background, rule: str,
                      min_share: float = 0.02) -> dict:
    """How well one click selects each true object (``objects`` / ``visible``: boolean
    (M, H, W), full and visible shapes) of at least ``min_share`` of the canvas.

    A click at the object's most interior visible pixel selects what ``edit.py select``
    does there. ``edit_iou``: IoU of the pixels that change when the selected paths are
    painted opaque in a colour of their own with the object's visible pixels;
    ``select_iou`` / ``select_precision``: the union of the selected paths' coverage
    against the object's full shape. Means over the objects, with the per-object values.
    """
    import torch

    from stages.masks import iou
    from vector.edit import object_at, selector
    from vector.raster import render_scene, scene_masks

    masks = scene_masks(scene, rule)
    select = selector(scene, masks=masks)  # each object found once, whichever click asks for it
    rows = []
    for index, (full, seen) in enumerate(zip(objects, visible)):
        point = click_point(seen) if full.sum() >= min_share * full.size else None
        if point is None:
            continue
        chosen = object_at(scene, *point, masks=masks, select=select) if len(scene) else []
        union = masks[chosen].any(0) if chosen else np.zeros_like(full)
        # Two renders with the selection in black and in white: a pixel changes when the
        # selection shows there, whatever colour it had before.
        painted = []
        for value in (0.0, 1.0):
            edited = scene.clone()
            for k in chosen:
                edited.paths[k].fill = torch.tensor([value, value, value, 1.0])
            with torch.no_grad():
                painted.append(render_scene(edited, background, rule).numpy())
        changed = np.abs(painted[1] - painted[0]).max(-1) >= 0.5
        rows.append({"object": index, "at": [round(float(point[0]), 1), round(float(point[1]), 1)], "paths": len(chosen),
                     "edit_iou": round(iou(changed, seen), 4), "select_iou": round(iou(union, full), 4),
                     "select_precision": round(float((union & full).sum() / union.sum()), 4) if union.any() else 0.0})
    figures = {key: (round(float(np.mean([r[key] for r in rows])), 4) if rows else None)
               for key in ("edit_iou", "select_iou", "select_precision")}
    figures["selection"] = rows
    return figures


def lpips_unavailable() -> str | None:
    """Why LPIPS cannot be computed here, or None when it can."""
    if importlib.util.find_spec("lpips") is None:
        return "the lpips package is not installed (pip install lpips)"
    hub = Path(os.environ.get("TORCH_HOME", "~/.cache/torch")).expanduser() / "hub" / "checkpoints"
    if not list(hub.glob("vgg16-*.pth")):
        return f"no VGG16 weights in {hub}"
    return None


def lpips_distance(result: np.ndarray, target: np.ndarray) -> float:
    import lpips
    import torch

    model = lpips.LPIPS(net="vgg", verbose=False)
    to_tensor = lambda a: torch.as_tensor(a, dtype=torch.float32).permute(2, 0, 1)[None] * 2 - 1  # noqa: E731
    with torch.no_grad():
        return float(model(to_tensor(result), to_tensor(target)))


def clip_unavailable(model: str, caption: str | None) -> str | None:
    if not caption:
        return "no caption given (evaluation.metrics.caption)"
    if importlib.util.find_spec("transformers") is None or importlib.util.find_spec("huggingface_hub") is None:
        return "transformers is not installed (pip install 'layervec[sds]')"
    from huggingface_hub import snapshot_download

    try:
        snapshot_download(model, local_files_only=True)
    except Exception:  # noqa: BLE001 - any failure means: not in the local cache
        return f"CLIP weights {model!r} are not in the local Hugging Face cache"
    return None


def clip_similarity(result: np.ndarray, caption: str, model: str) -> float:
    import torch
    from huggingface_hub import snapshot_download
    from transformers import CLIPModel, CLIPProcessor

    folder = snapshot_download(model, local_files_only=True)
    clip, processor = CLIPModel.from_pretrained(folder), CLIPProcessor.from_pretrained(folder)
    inputs = processor(text=[caption], images=[(result * 255).astype(np.uint8)], return_tensors="pt", padding=True)
    with torch.no_grad():
        out = clip(**inputs)
    image, text = out.image_embeds, out.text_embeds
    return float(torch.nn.functional.cosine_similarity(image, text).item())


class Evaluate(Stage):
    VERSION = 6
    LIBRARIES = ("torch", "scikit-image", "numpy", "resvg-py")

    def __init__(self, vec_masks: int = 4, vec_inside: float = 0.85, vec_touch: float = 0.05,
                 vec_min_share: float = 0.02, speck_area: float = 16.0, seed: int = 0,
                 caption: str | None = None, clip_model: str = "openai/clip-vit-base-patch32",
                 background=(1.0, 1.0, 1.0)):
        if vec_masks < 1 or not 0 < vec_inside <= 1:
            raise UserError("evaluation.metrics.vec_masks must be >= 1 and vec_inside in (0, 1]")
        self.vec_masks, self.vec_inside, self.vec_min_share = int(vec_masks), float(vec_inside), float(vec_min_share)
        self.vec_touch = float(vec_touch)
        if not speck_area >= 0:
            raise UserError(f"evaluation.metrics.speck_area must be >= 0 (px at 512), got {speck_area!r}")
        self.speck_area = float(speck_area)
        self.seed, self.caption, self.clip_model = check_seed(seed, "evaluation.metrics.seed"), caption, clip_model
        self.background = tuple(float(c) for c in background)

    def run(self, export: dict, image: dict, segmentation: dict) -> dict:
        from stages.export import image_metrics
        from stages.objects import draw_svg
        from vector.raster import scene_masks
        from vector.svg import from_svg

        target, result = image["image"], export["final"]
        scene, background, rule = from_svg(export["final.svg"])
        background = background if background is not None else self.background  # a transparent SVG
        figures: dict = dict(image_metrics(result, target))
        height, width = target.shape[:2]
        figures["svg_mse"] = round(mse(draw_svg(export["final.svg"], width, height, background), target), 6)
        drawn = scene_masks(scene, rule)
        masks = load_masks(segmentation)
        eligible = [k for k, m in enumerate(masks) if m.sum() >= self.vec_min_share * m.size]
        true_objects = "visible" in segmentation
        if true_objects:  # every true object counts, none is drawn at random
            chosen = eligible
        else:
            chosen = sorted(np.random.default_rng(self.seed).choice(eligible, min(self.vec_masks, len(eligible)), replace=False).tolist()) \
                if eligible else []
        objects = masks[chosen]
        counted = interactions(drawn, objects, self.vec_inside, self.vec_touch)  # one count for VeC and its misses
        scores = vector_compactness(drawn, objects, counted=counted) if chosen else []
        valid = [s for s in scores if s == s]
        figures["vec"] = round(float(np.mean(valid)), 4) if valid else None
        figures["vec_masks"] = [round(s, 4) if s == s else None for s in scores]
        figures["vec_misses"] = vec_misses(drawn, objects, counted=counted)
        speck = specks(drawn, self.speck_area * length_scale(target) ** 2)
        figures["specks"] = int(speck.sum())
        if speck.sum() >= SPECK_SHARE * len(speck) and is_flat(target):
            figures["specks_note"] = (f"{int(speck.sum())} of the {len(speck)} paths are specks, dots that mend a pixel "
                                      "or two of an edge and show as flecks when the SVG is drawn larger "
                                      "(preset=compact places no path on so small an error of flat artwork)")
        # A speck lies inside whatever object its pixel is in, so each one counts for VeC.
        solid = [s for s in (vector_compactness(drawn[~speck], objects, self.vec_inside, self.vec_touch)
                             if chosen else []) if s == s]
        figures["vec_without_specks"] = round(float(np.mean(solid)), 4) if solid else None
        figures["background_repaints"] = background_repaints(scene, drawn, target, alpha=image.get("alpha"))
        renders = lod_renders(scene, background, rule)
        figures.update(lod_figures(renders, target))
        # The renders travel as 8-bit images for the run folder's strip (report()).
        figures.update({f"render_{name}": np.round(image * 255).astype(np.uint8) for name, image in renders.items()})
        if true_objects:
            visible = load_masks({"masks": segmentation["visible"], "canvas": segmentation["canvas"]})
            figures.update(selection_figures(scene, masks, visible, background, rule, self.vec_min_share))
        figures["num_paths"] = len(scene)
        figures["num_layers"] = scene.num_layers
        figures["num_contours"] = sum(len(p.contours or [1]) for p in scene.paths)
        figures["svg_bytes"] = len(export["final.svg"].encode("utf-8"))
        reason = lpips_unavailable()
        figures["lpips"], figures["lpips_reason"] = (None, reason) if reason else (round(lpips_distance(result, target), 5), None)
        reason = clip_unavailable(self.clip_model, self.caption)
        figures["clip"], figures["clip_reason"] = (None, reason) if reason else \
            (round(clip_similarity(result, self.caption, self.clip_model), 5), None)
        return figures

    def report(self, artifact: dict, run_dir: Path) -> dict:
        from stages.images import save_png

        if artifact.get("specks_note"):
            log.info("%s", artifact["specks_note"])

        for key, value in artifact.items():
            if key.startswith("render_"):
                save_png(value.astype(np.float32) / 255.0, run_dir / "lod" / f"{key[len('render_'):]}.png")
        return {key: value for key, value in artifact.items() if not key.startswith("render_")}

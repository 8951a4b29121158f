"""Step 9: the paper's figures for one result, the same for every method.

- MSE, PSNR, SSIM of the final render against the input canvas;
- VeC, vector compactness: ``vec_masks`` masks drawn at random (seeded) from a
  segmentation of the input (masks of at least ``vec_min_share`` of the canvas); for each,
  the share of the paths interacting with it (more than ``vec_touch`` of the path's area
  inside it, so that anti-aliased edge slivers do not count) that lie more than
  ``vec_inside`` of their area inside it; VeC is the mean over the masks, in [0, 1];
- path, layer and contour counts and the SVG's size in bytes;
- LPIPS (VGG) and CLIP similarity only where their weights are on this machine; otherwise
  ``null`` with the reason.
"""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np

from pipeline import Stage, UserError
from stages.segment import load_masks


def vector_compactness(path_masks: np.ndarray, masks: np.ndarray, inside: float = 0.85,
                       touch: float = 0.0) -> list[float]:
    """VeC of each semantic mask: paths > ``inside`` within it / paths interacting with it.

    ``path_masks`` (P, H, W) and ``masks`` (M, H, W) boolean. A path interacts with a mask
    when more than ``touch`` of its area lies in it (0: any shared pixel). A mask no path
    interacts with gives NaN (left out of means).
    """
    count = len(path_masks)
    areas = path_masks.reshape(count, -1).sum(1) if count else np.zeros(0)
    scores = []
    for mask in masks:
        shared = (path_masks & mask).reshape(count, -1).sum(1) if count else np.zeros(0)
        touching = (shared > 0) & (shared > touch * areas)
        if not touching.any():
            scores.append(float("nan"))
            continue
        within = shared[touching] > inside * areas[touching]
        scores.append(float(within.mean()))
    return scores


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
    VERSION = 1
    LIBRARIES = ("torch", "scikit-image", "numpy")

    def __init__(self, vec_masks: int = 4, vec_inside: float = 0.85, vec_touch: float = 0.05,
                 vec_min_share: float = 0.02, seed: int = 0,
                 caption: str | None = None, clip_model: str = "openai/clip-vit-base-patch32"):
        if vec_masks < 1 or not 0 < vec_inside <= 1:
            raise UserError("evaluation.metrics.vec_masks must be >= 1 and vec_inside in (0, 1]")
        self.vec_masks, self.vec_inside, self.vec_min_share = int(vec_masks), float(vec_inside), float(vec_min_share)
        self.vec_touch = float(vec_touch)
        self.seed, self.caption, self.clip_model = int(seed), caption, clip_model

    def run(self, export: dict, image: dict, segmentation: dict) -> dict:
        from stages.export import image_metrics
        from vector.raster import scene_masks
        from vector.svg import from_svg

        target, result = image["image"], export["final"]
        scene, _, rule = from_svg(export["final.svg"])
        figures: dict = dict(image_metrics(result, target))
        drawn = scene_masks(scene, rule)
        masks = load_masks(segmentation)
        eligible = [k for k, m in enumerate(masks) if m.sum() >= self.vec_min_share * m.size]
        chosen = sorted(np.random.default_rng(self.seed).choice(eligible, min(self.vec_masks, len(eligible)), replace=False).tolist()) \
            if eligible else []
        scores = vector_compactness(drawn, masks[chosen], self.vec_inside, self.vec_touch) if chosen else []
        valid = [s for s in scores if s == s]
        figures["vec"] = round(float(np.mean(valid)), 4) if valid else None
        figures["vec_masks"] = [round(s, 4) if s == s else None for s in scores]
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
        return dict(artifact)

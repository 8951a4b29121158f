"""Step 5, Stage I: optimise the structure paths' shapes toward their masks, layer by layer.

Every mask gets a random colour (channels uniform in [``colour_low``, 1]). For each layer
the mask image (its masks in their colours on black) is compared with the vector image
(its paths alone in the same colours on black):

    loss = sum_layers MSE(vector_j, masks_j)
         + overlap_weight * sum_layers sum_pixels ReLU(theta - overlap_j)
         + composite_weight * MSE(all paths in their real colours over white, input)

where overlap_j draws the layer's paths in black at ``overlap_alpha`` over white, so any
pixel under two or more paths falls below theta. ``overlap_weight`` is given for a
512 x 512 pixel sum and scaled to the canvas area. Adam on points (``lr_points``) and
real colours (``lr_colours``). ``iterations=0`` and ``overlap_weight=0`` are the paper's
ablations. A canvas larger than ``max_size`` (long side, px; not in the paper, which works at
512) is optimised shrunk to that size, its masks and target averaged down, and the points
scaled back: the shapes are fitted as well there, at a quarter of the cost per halving, and
the refit stage fits their edges to the input at full size. Output: the optimised scene
plus the paths' IoU with their masks before and after.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from pipeline import Stage, UserError, check_seed
from stages.images import REFERENCE_SIZE, check_filter
from stages.segment import load_masks

# torch and the vector core are imported where they are used: a fully cached run never needs them.
if TYPE_CHECKING:
    from vector.scene import Scene

log = logging.getLogger(__name__)


def path_ious(scene: Scene, masks: np.ndarray) -> np.ndarray:
    """IoU of each path's coverage (>= 0.5) with the mask at the same position of ``masks``."""
    from vector.raster import scene_masks

    drawn = scene_masks(scene)
    inter = np.logical_and(drawn, masks).sum((1, 2))
    union = np.logical_or(drawn, masks).sum((1, 2))
    return inter / np.maximum(union, 1)


def shrink(masks: np.ndarray, picture: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``masks`` (bool (M, H, W)) and ``picture`` ((H, W, 3) in [0, 1]) averaged down to a
    long side of ``size`` px, the aspect ratio kept; a pixel is in a mask where the mask
    covers at least half of it."""
    import cv2

    height, width = masks.shape[1:]
    factor = size / max(height, width)
    shape = (max(1, round(width * factor)), max(1, round(height * factor)))
    small = np.stack([cv2.resize(m.astype(np.float32), shape, interpolation=cv2.INTER_AREA) >= 0.5 for m in masks]) \
        if len(masks) else np.zeros((0, shape[1], shape[0]), bool)
    return small, cv2.resize(np.asarray(picture, np.float32), shape, interpolation=cv2.INTER_AREA)


class StructureOptimizer(Stage):
    VERSION = 1
    LIBRARIES = ("torch", "opencv-contrib-python-headless")

    def __init__(self, iterations: int = 50, lr_points: float = 1.0, lr_colours: float = 0.01,
                 betas=(0.9, 0.9), eps: float = 1e-6, overlap_weight: float = 2e-7, overlap_theta: float = 178 / 255,
                 overlap_alpha: float = 0.3, composite_weight: float = 0.02, colour_low: float = 0.2,
                 seed: int = 0, device: str = "cpu", max_size: int | None = None, filter_radius: float | None = None,
                 filter_radius_photo: float | None = None):
        if iterations < 0 or overlap_weight < 0 or composite_weight < 0:
            raise UserError("structure.iterations, overlap_weight and composite_weight must be >= 0")
        self.filter_radius, self.filter_radius_photo = check_filter(filter_radius, filter_radius_photo, "structure")
        if max_size is not None and max_size < 16:
            raise UserError(f"structure.max_size must be at least 16 (px) or null, got {max_size!r}")
        self.max_size = None if max_size is None else int(max_size)
        self.iterations, self.lr_points, self.lr_colours = int(iterations), float(lr_points), float(lr_colours)
        self.betas, self.eps = tuple(betas), float(eps)
        self.overlap_weight, self.overlap_theta, self.overlap_alpha = float(overlap_weight), float(overlap_theta), float(overlap_alpha)
        self.composite_weight, self.colour_low = float(composite_weight), float(colour_low)
        self.seed, self.device = check_seed(seed, "structure.seed"), device

    def run(self, scene: dict, layers: dict, image: dict) -> dict:
        import torch

        from torch.nn.functional import mse_loss

        from stages.images import prefilter_for
        from vector.optim import Adam
        from vector.raster import composite, coverage
        from vector.scene import Scene

        device = torch.device(self.device)
        arrays = scene
        scene = Scene.from_arrays(arrays, device=device)
        # The path initialisation may hand over its own masks (completed under the masks in
        # front); otherwise each path's mask is the layered mask it was traced from.
        masks = load_masks(arrays) if "masks" in arrays else load_masks(layers)[[p.id for p in scene.paths]]
        before = path_ious(scene, masks)
        picture, full_masks = image["image"], masks
        full_height, full_width = masks.shape[1:]
        if self.max_size is not None and max(full_height, full_width) > self.max_size:
            masks, picture = shrink(masks, picture, self.max_size)
        target = torch.as_tensor(picture, device=device)
        height, width = masks.shape[1:]
        # x and y scales from the full canvas to the one optimised on
        to_small = torch.tensor([width / full_width, height / full_height], device=device)
        for path in scene.paths:
            path.points = path.points * to_small
        layer_of = [p.layer for p in scene.paths]
        layer_ids = sorted(set(layer_of))
        generator = torch.Generator().manual_seed(self.seed)
        colours = (self.colour_low + (1 - self.colour_low) * torch.rand(len(scene), 3, generator=generator)).to(device)
        mask_tensor = torch.as_tensor(masks, device=device)
        mask_images = {}
        for layer in layer_ids:
            picture = torch.zeros(height, width, 3, device=device)
            for k in np.flatnonzero(np.array(layer_of) == layer):
                picture[mask_tensor[k]] = colours[k]
            mask_images[layer] = picture
        keep = {layer: [l == layer for l in layer_of] for layer in layer_ids}
        points = [p.points.clone().requires_grad_() for p in scene.paths]
        fills = torch.stack([p.fill for p in scene.paths]).clone().requires_grad_()
        optimizer = Adam([{"params": points, "lr": self.lr_points},
                           {"params": [fills], "lr": self.lr_colours}], betas=self.betas, eps=self.eps)
        opaque_random = torch.cat([colours, torch.ones(len(scene), 1, device=device)], 1)
        shadow = torch.tensor([[0.0, 0.0, 0.0, self.overlap_alpha]], device=device).expand(len(scene), 4)
        black, white = torch.zeros(3, device=device), torch.ones(3, device=device)
        overlap_weight = self.overlap_weight * REFERENCE_SIZE ** 2 / (height * width)
        losses = []
        # The flatness is the input's; the band is for the canvas optimised on.
        with prefilter_for(image["image"], self.filter_radius, self.filter_radius_photo, max(height, width)):
            for _ in tqdm(range(self.iterations), desc="structure", leave=False, disable=None):
                optimizer.zero_grad()
                cov = coverage(points, width, height)
                loss = torch.zeros((), device=device)
                for layer in layer_ids:
                    part = cov.only(keep[layer])
                    loss = loss + mse_loss(composite(part, opaque_random, black), mask_images[layer])
                    if overlap_weight > 0:
                        # One channel: the shadows are grey, and three would triple the cost.
                        shade = composite(part, shadow, white[:1])[..., 0]
                        loss = loss + overlap_weight * torch.relu(self.overlap_theta - shade).sum()
                if self.composite_weight > 0:
                    loss = loss + self.composite_weight * mse_loss(composite(cov, fills, white), target)
                loss.backward()
                optimizer.step()
                with torch.no_grad():
                    fills.clamp_(0.0, 1.0)
                losses.append(loss.item())
        with torch.no_grad():
            for path, p, f in zip(scene.paths, points, fills):
                path.points, path.fill = p.detach() / to_small, f.detach()
        after = path_ious(scene, full_masks)
        return {**scene.to_arrays(), "iou_before": before.astype(np.float32), "iou_after": after.astype(np.float32),
                "losses": [round(v, 6) for v in losses]}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        return {"structure_iou_before": round(float(np.mean(artifact["iou_before"])), 4),
                "structure_iou_after": round(float(np.mean(artifact["iou_after"])), 4)}

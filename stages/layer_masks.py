"""Step 3: arrange the masks in layers, back to front.

Layer 0 holds only the full-canvas background mask. Each mask U, in segmentation order
(most simplified level first, largest first), walks the layers from the back; against
each mask M of a layer, with I = |U and M|:

- I / |U or M| > ``duplicate_iou``: U duplicates M, drop U;
- I / |M| >= ``swallow_fraction`` and |U| > |M|: U swallows most of a mask from a coarser
  level, drop U;
- I / |U| >= ``inside_fraction`` and |U| < |M|: U lies inside M, try the next layer (a new
  one in front if this was the front one);
- no rule fired for any M of the layer: U joins it.

With ``plain_background`` (an RGB tolerance; null = off), masks lying at least
``background_share`` inside the image's plain background (``stages.images.plain_background``:
the border's colour, connected to the border) are left out, and the others lose what they
cover of it: the background path draws it, and it is not drawn again in front of the objects.

All placed masks are kept here; ``select_structure`` (used by the path initialisation)
applies the structure budget, so that a sweep over ``num_paths`` reuses this stage.
Output artifact: ``masks`` (bit-packed, back to front), ``mask_layer``, ``mask_level``,
``canvas``.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from pipeline import Stage, UserError
from stages.masks import BoxedMask, pack
from stages.segment import load_masks

log = logging.getLogger(__name__)

BACKGROUND_LEVEL = -1


class LayerMasks(Stage):
    VERSION = 3
    LIBRARIES = ("numpy",)

    def __init__(self, duplicate_iou: float = 0.7, swallow_fraction: float = 0.5, inside_fraction: float = 0.5,
                 plain_background: float | None = None, background_share: float = 0.8):
        if plain_background is not None and plain_background <= 0:
            raise UserError(f"layer_masks.plain_background must be > 0 (an RGB distance) or null, got {plain_background!r}")
        self.plain_background = None if plain_background is None else float(plain_background)
        for name, value in (("duplicate_iou", duplicate_iou), ("swallow_fraction", swallow_fraction),
                            ("inside_fraction", inside_fraction), ("background_share", background_share)):
            if not 0 < value <= 1:
                raise UserError(f"layer_masks.{name} must be in (0, 1], got {value!r}")
        self.duplicate_iou = float(duplicate_iou)
        self.swallow_fraction = float(swallow_fraction)
        self.inside_fraction = float(inside_fraction)
        self.background_share = float(background_share)

    def place(self, candidate: BoxedMask, layers: list[list[BoxedMask]]) -> int | None:
        """The layer ``candidate`` joins (``len(layers)`` = a new front layer), or None to drop it."""
        layer = 0
        while layer < len(layers):
            inside = False
            for other in layers[layer]:
                shared = candidate.intersection(other)
                if shared == 0:
                    continue
                union = candidate.area + other.area - shared
                if shared / union > self.duplicate_iou:
                    return None
                if shared / other.area >= self.swallow_fraction and candidate.area > other.area:
                    return None
                if shared / candidate.area >= self.inside_fraction and candidate.area < other.area:
                    inside = True
            if not inside:
                return layer
            layer += 1
        return layer

    def run(self, masks: dict, image: dict | None = None) -> dict:
        stack = load_masks(masks)
        levels = masks["mask_level"]
        height, width = stack.shape[1:]
        plain = np.zeros((height, width), bool)
        if self.plain_background is not None and image is not None:
            from stages.images import plain_background

            plain = plain_background(image["image"], self.plain_background)
        background = BoxedMask.of(np.ones((height, width), bool))
        layers: list[list[BoxedMask]] = [[background]]
        members: list[list[int]] = [[-1]]
        for index in range(len(stack)):
            mask = stack[index]
            on_background = np.count_nonzero(mask & plain)
            if on_background >= self.background_share * np.count_nonzero(mask):
                continue
            if on_background:
                # What a mask takes of the plain background (a notch or a gap between two
                # parts that a coarse level filled in) is drawn by the background path: a
                # shape that covered it would need a patch of background colour in front.
                mask = mask & ~plain
                stack[index] = mask
            candidate = BoxedMask.of(mask)
            if candidate.area == 0:
                continue
            layer = self.place(candidate, layers)
            if layer is None:
                continue
            if layer == len(layers):
                layers.append([])
                members.append([])
            layers[layer].append(candidate)
            members[layer].append(index)

        order = [(layer, index) for layer, indices in enumerate(members) for index in indices if index >= 0]
        kept = [np.ones((height, width), bool)] + [stack[index] for _, index in order]
        return {
            "masks": pack(np.stack(kept)),
            "mask_layer": np.array([0] + [layer for layer, _ in order], np.int64),
            "mask_level": np.array([BACKGROUND_LEVEL] + [int(levels[index]) for _, index in order], np.int64),
            "canvas": [width, height],
        }

    def report(self, artifact: dict, run_dir: Path) -> dict:
        layer = artifact["mask_layer"]
        return {"layered_masks": int(len(layer)), "layered_layers": int(layer.max()) + 1}


def select_structure(layers: dict, budget: int) -> tuple[np.ndarray, np.ndarray]:
    """The structure budget: the background and the ``budget - 1`` largest other masks.

    Returns (indices into the layered masks, back-to-front order kept; their layers
    renumbered so that no layer is empty).
    """
    masks = np.asarray(layers["masks"])
    width = layers["canvas"][0]
    areas = np.unpackbits(masks, axis=-1, count=width).reshape(len(masks), -1).sum(1)
    others = np.arange(1, len(masks))
    chosen = others[np.lexsort((others, -areas[others]))][: max(0, budget - 1)]
    indices = np.concatenate([[0], np.sort(chosen)]).astype(np.int64)
    old = np.asarray(layers["mask_layer"])[indices]
    renumbered = np.searchsorted(np.unique(old), old)
    return indices, renumbered.astype(np.int64)

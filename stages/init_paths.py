"""Step 4: one closed path per structure mask, by tracing and Douglas-Peucker.

The structure budget ``structure_fraction * num_paths`` picks the background and the
largest layered masks (``stages.layer_masks.select_structure``); ``structure_fraction_flat``
(not in the paper), when given, replaces the fraction on flat-colour artwork
(``stages.segment.is_flat``), whose masks are its objects, where a photo's largest masks
are colour amalgams that Stage II has to paint over. Each mask's outline
(pieces bridged, holes slit open) is, with ``outline: polygon`` (the paper's), simplified
with tolerance ``epsilon`` (pixels at 512 px, scaled to the canvas), every polygon edge a
straight cubic segment; with ``outline: curves``, fitted by cubics within
``fit_tolerance`` (px at 512) with its corners kept; the fill is the input's mean colour
inside the mask, opaque. With ``complete_hidden`` each mask first grows, within its convex
hull, under the masks in front of it (``complete_hidden``).
Output artifact: the scene (``scene_*`` arrays, see ``vector.scene``; a path's id is the
index of its mask in the layered masks) and ``masks``, the masks the paths were traced
from, in scene order (Stage I fits to them).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline import Stage, UserError, check_flag
from stages.images import length_scale
from stages.layer_masks import select_structure
from stages.segment import flat_or, load_masks

# torch and the vector core are imported where they are used: a fully cached run never needs them.
if TYPE_CHECKING:
    import torch


def mean_colour(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean RGB of ``image`` under a boolean mask (the image mean when the mask is empty)."""
    return image[mask].mean(0) if mask.any() else image.reshape(-1, 3).mean(0)


OUTLINES = ("polygon", "curves")


def trace_path(mask: np.ndarray, epsilon: float, bridge_width: float, outline: str = "polygon",
               tolerance: float = 0.5) -> torch.Tensor:
    """The (3S, 2) cubic points of a mask's outline, pixels: ``polygon``, the Douglas-Peucker
    polygon (tolerance ``epsilon``) with straight segments (the paper's); ``curves``, cubics
    fitted within ``tolerance`` with the corners kept (``vector.fitting``)."""
    width = max(1, int(round(bridge_width)))
    if outline == "curves":
        from vector.fitting import mask_to_curves

        return mask_to_curves(mask, tolerance, width)
    from vector.geometry import mask_to_polygon, polygon_to_points

    return polygon_to_points(mask_to_polygon(mask, epsilon, width))


# Whatever the canvas, an outline farther than half a pixel from its mask's boundary draws
# wrong edge pixels; on a plain background nothing in Stage II mends them (no path goes
# there), so the scaled tolerance stops at this many pixels of the canvas.
MAX_MISFIT = 0.5


def outline_tolerance(fit_tolerance: float, scale: float) -> float:
    """The curve fit's tolerance in canvas px: ``fit_tolerance`` (px at 512) times the
    canvas ``scale`` (``stages.images.length_scale``), at most ``MAX_MISFIT``."""
    return min(fit_tolerance * scale, MAX_MISFIT)


def check_outline(outline: str, tolerance: float, node: str) -> None:
    if outline not in OUTLINES:
        raise UserError(f"{node}.outline must be one of {', '.join(OUTLINES)}, got {outline!r}")
    if tolerance <= 0:
        raise UserError(f"{node}.fit_tolerance must be > 0 (pixels at 512 px), got {tolerance!r}")


def complete_hidden(masks: np.ndarray) -> np.ndarray:
    """Masks (M, H, W) in drawing order, each extended within its convex hull under the
    masks drawn after it: what a shape hides behind the shapes in front of it is unseen,
    and a whole disc, ellipse or box behind them is the likeliest shape (a face continues
    under its eyes, an ear under the head). The render does not change, since the added
    pixels are covered; the first mask (the background) is left as it is."""
    from skimage.morphology import convex_hull_image

    completed = masks.copy()
    in_front = np.zeros(masks.shape[1:], bool)
    for index in range(len(masks) - 1, 0, -1):
        if in_front.any() and masks[index].any():
            completed[index] |= convex_hull_image(masks[index]) & in_front
        in_front |= masks[index]
    return completed


class DouglasPeuckerInit(Stage):
    VERSION = 2  # 2: the artifact carries the masks the paths were traced from
    LIBRARIES = ("numpy", "opencv-contrib-python-headless", "scipy")

    def __init__(self, num_paths: int, structure_fraction: float = 0.5, epsilon: float = 5.0, bridge_width: float = 3.0,
                 outline: str = "polygon", fit_tolerance: float = 1.0, complete_hidden: bool = False,
                 structure_fraction_flat: float | None = None):
        check_outline(outline, fit_tolerance, "init_paths")
        self.complete_hidden = check_flag(complete_hidden, "init_paths.complete_hidden")
        self.outline, self.fit_tolerance = outline, float(fit_tolerance)
        for name, fraction in (("structure_fraction", structure_fraction), ("structure_fraction_flat", structure_fraction_flat)):
            if fraction is not None and not 0 < fraction <= 1:
                raise UserError(f"init_paths.{name} must be in (0, 1], got {fraction!r}")
        if structure_fraction is None:
            raise UserError("init_paths.structure_fraction must be a number in (0, 1], got null")
        if epsilon <= 0 or bridge_width <= 0:
            raise UserError("init_paths.epsilon and bridge_width must be > 0 (pixels at 512 px)")
        self.budget = max(1, int(structure_fraction * num_paths))
        self.budget_flat = None if structure_fraction_flat is None else max(1, int(structure_fraction_flat * num_paths))
        self.epsilon, self.bridge_width = float(epsilon), float(bridge_width)

    def run(self, layers: dict, image: dict) -> dict:
        from stages.masks import pack
        from vector.scene import Scene

        picture = image["image"]
        scale = length_scale(picture)
        masks = load_masks(layers)
        height, width = masks.shape[1:]
        indices, layer_of = select_structure(layers, flat_or(picture, self.budget, self.budget_flat))
        chosen = masks[indices]
        if self.complete_hidden:
            chosen = complete_hidden(chosen)
        scene = Scene(width, height)
        for mask, visible, index, layer in zip(chosen, masks[indices], indices, layer_of):
            points = trace_path(mask, self.epsilon * scale, self.bridge_width * scale, self.outline,
                                outline_tolerance(self.fit_tolerance, scale))
            path = scene.append(points, mean_colour(picture, visible), layer=int(layer), role="structure")
            path.id = int(index)
        return {**scene.to_arrays(), "masks": pack(chosen), "canvas": [width, height]}

    def report(self, artifact: dict, run_dir) -> dict:
        layers = artifact["scene_layers"]
        return {"structure_masks": int(len(layers)), "structure_layers": int(layers.max()) + 1 if len(layers) else 0}

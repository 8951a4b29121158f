"""Step 4: one closed path per structure mask, by tracing and Douglas-Peucker.

The structure budget ``structure_fraction * num_paths`` picks the background and the
largest layered masks (``stages.layer_masks.select_structure``). Each mask's outline (pieces bridged, holes slit open) is simplified with tolerance
``epsilon`` (pixels at 512 px, scaled to the canvas); every polygon edge becomes a straight
cubic segment; the fill is the input's mean colour inside the mask, opaque. Output
artifact: the scene (``scene_*`` arrays, see ``vector.scene``); a path's id is the index
of its mask in the layered masks.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline import Stage, UserError
from stages.images import length_scale
from stages.layer_masks import select_structure
from stages.segment import load_masks

# torch and the vector core are imported where they are used: a fully cached run never needs them.
if TYPE_CHECKING:
    import torch


def mean_colour(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean RGB of ``image`` under a boolean mask (the image mean when the mask is empty)."""
    return image[mask].mean(0) if mask.any() else image.reshape(-1, 3).mean(0)


def trace_path(mask: np.ndarray, epsilon: float, bridge_width: float) -> torch.Tensor:
    """The (3V, 2) cubic points of a mask's Douglas-Peucker outline, pixels."""
    from vector.geometry import mask_to_polygon, polygon_to_points

    return polygon_to_points(mask_to_polygon(mask, epsilon, max(1, int(round(bridge_width)))))


class DouglasPeuckerInit(Stage):
    VERSION = 1
    LIBRARIES = ("numpy", "opencv-contrib-python-headless", "scipy")

    def __init__(self, num_paths: int, structure_fraction: float = 0.5, epsilon: float = 5.0, bridge_width: float = 3.0):
        if not 0 < structure_fraction <= 1:
            raise UserError(f"init_paths.structure_fraction must be in (0, 1], got {structure_fraction!r}")
        if epsilon <= 0 or bridge_width <= 0:
            raise UserError("init_paths.epsilon and bridge_width must be > 0 (pixels at 512 px)")
        self.budget = max(1, int(structure_fraction * num_paths))
        self.epsilon, self.bridge_width = float(epsilon), float(bridge_width)

    def run(self, layers: dict, image: dict) -> dict:
        from vector.scene import Scene

        picture = image["image"]
        scale = length_scale(picture)
        masks = load_masks(layers)
        height, width = masks.shape[1:]
        indices, layer_of = select_structure(layers, self.budget)
        scene = Scene(width, height)
        for index, layer in zip(indices, layer_of):
            points = trace_path(masks[index], self.epsilon * scale, self.bridge_width * scale)
            path = scene.append(points, mean_colour(picture, masks[index]), layer=int(layer), role="structure")
            path.id = int(index)
        return scene.to_arrays()

    def report(self, artifact: dict, run_dir) -> dict:
        layers = artifact["scene_layers"]
        return {"structure_masks": int(len(layers)), "structure_layers": int(layers.max()) + 1 if len(layers) else 0}

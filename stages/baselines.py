"""The paper's baselines, built from the same stages and rasterizer.

- ``RandomPaths``: ``multiplier * num_paths`` random closed paths (DiffVG and O&R start
  here; LIVE starts from an empty canvas with ``multiplier=0``): circles of ``segments``
  cubic segments, radius ``radius`` (share of the canvas, uniform in the range), at
  uniform positions, in the input's colour at their centre, opaque.
- ``ReducePaths`` (O&R): keep the ``num_paths`` paths whose removal changes the render
  most (sum of absolute differences), in their order.
- ``VTracer``: the external, non-differentiable tracer ``vtracer`` (optional extra
  ``baselines``); its SVG is read into a scene like any other.

The optimisation itself is ``stages.visual.VisualRefinement`` with other settings (see
``conf/method/``).
"""
from __future__ import annotations

import importlib.util
import io

import numpy as np

from pipeline import Stage, UserError, check_seed


class RandomPaths(Stage):
    VERSION = 1
    LIBRARIES = ("torch", "numpy")

    def __init__(self, num_paths: int, multiplier: float = 1.0, segments: int = 4, radius=(0.02, 0.1), seed: int = 0):
        if multiplier < 0 or segments < 1 or not 0 < radius[0] <= radius[1]:
            raise UserError("random paths need multiplier >= 0, segments >= 1 and 0 < radius[0] <= radius[1]")
        self.count = int(round(multiplier * num_paths))
        self.segments, self.radius, self.seed = int(segments), (float(radius[0]), float(radius[1])), check_seed(seed, "baselines.random_paths.seed")

    def run(self, image: dict) -> dict:
        from vector.geometry import circle_points
        from vector.scene import Scene

        picture = image["image"]
        height, width = picture.shape[:2]
        rng = np.random.default_rng(self.seed)
        scene = Scene(width, height)
        for _ in range(self.count):
            x, y = rng.uniform(0, width), rng.uniform(0, height)
            r = rng.uniform(*self.radius) * max(width, height)
            colour = picture[min(int(y), height - 1), min(int(x), width - 1)]
            scene.append(circle_points(x, y, r, self.segments), (*colour, 1.0), layer=0, role="visual")
        return scene.to_arrays()


class ReducePaths(Stage):
    VERSION = 1
    LIBRARIES = ("torch",)

    def __init__(self, num_paths: int, background=(1.0, 1.0, 1.0)):
        self.num_paths, self.background = int(num_paths), tuple(float(c) for c in background)

    def run(self, scene: dict) -> dict:
        import torch

        from vector.raster import removal_change, scene_coverage
        from vector.scene import Scene

        scene = Scene.from_arrays(scene)
        if len(scene) > self.num_paths:
            with torch.no_grad():
                cov = scene_coverage(scene)
                fills = torch.stack([p.fill for p in scene.paths])
                bg = torch.tensor(self.background)
                contribution = [removal_change(cov, fills, bg, k) for k in range(len(scene))]
            keep = set(np.argsort(contribution)[::-1][: self.num_paths].tolist())
            scene.paths = [p for k, p in enumerate(scene.paths) if k in keep]
        return scene.to_arrays()


class VTracer(Stage):
    """``vtracer`` with its own settings (``colormode``, ``filter_speckle``, ...); the
    path count is vtracer's, not ``num_paths``."""

    VERSION = 1
    LIBRARIES = ("vtracer",)

    def __init__(self, **settings):
        if importlib.util.find_spec("vtracer") is None:
            raise UserError("method=vtracer needs vtracer: pip install 'layervec[baselines]'")
        self.settings = settings

    def run(self, image: dict) -> dict:
        import vtracer
        from PIL import Image

        from vector.svg import from_svg

        picture = (np.clip(image["image"], 0, 1) * 255).round().astype(np.uint8)
        buffer = io.BytesIO()
        Image.fromarray(picture).save(buffer, format="PNG")
        svg = vtracer.convert_raw_image_to_svg(buffer.getvalue(), img_format="png", **self.settings)
        scene, _, _ = from_svg(svg)
        for path in scene.paths:
            path.role, path.layer = "visual", 0
        return scene.to_arrays()

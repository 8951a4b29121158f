"""Step 6: fit the structure paths' colours, then freeze the structure paths.

- ``dominant``: quantise the input with k-means (``k`` colours); a path takes the most
  frequent quantised colour among the pixels it covers that no path in front covers
  (all the pixels it covers when too few are visible, the image mean when it covers none).
- ``mse``: keep the shapes and optimise only the RGB fills against the input with Adam.

Output artifact: the scene (frozen structure paths), ``quantised`` (the k-means image,
which Stage II reuses), ``structure.svg`` and ``upto`` (renders of the accumulated layers).
``structure.svg`` is written as ``final.svg`` is (``svg``: the export stage's settings), so
that the structure of a transparent emoji is transparent too and both have one size.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from tqdm import tqdm

from pipeline import Stage, UserError
from stages.images import save_png

# torch and the vector core are imported where they are used: a fully cached run never needs them.
if TYPE_CHECKING:
    from vector.scene import Scene


def quantise(image: np.ndarray, k: int, seed: int, iterations: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """k-means colour quantisation of an (H, W, 3) image in [0, 1].

    Returns (labels (H, W) int, palette (k', 3)); k' <= k when the image has fewer colours.
    """
    pixels = image.reshape(-1, 3).astype(np.float32)
    distinct = np.unique(pixels, axis=0)
    if len(distinct) <= k:
        labels = np.unique(pixels, axis=0, return_inverse=True)[1].reshape(image.shape[:2])
        return labels, distinct
    cv2.setRNGSeed(seed)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, iterations, 1e-4)
    _, labels, palette = cv2.kmeans(pixels, k, None, criteria, 1, cv2.KMEANS_PP_CENTERS)
    return labels.reshape(image.shape[:2]), palette


def fit_fills(scene: Scene, image: np.ndarray, iterations: int, lr: float) -> None:
    """Fit the RGB fills of ``scene``'s paths (shapes fixed, alpha kept) to ``image``
    ((H, W, 3) in [0, 1]) by MSE: ``iterations`` Adam steps of size ``lr``, from the fills
    the paths have; the fills are set in place."""
    import torch
    from torch.nn.functional import mse_loss

    from vector.optim import Adam
    from vector.raster import composite, scene_coverage

    target = torch.as_tensor(image)
    with torch.no_grad():
        cov = scene_coverage(scene)
    rgb = torch.stack([p.fill[:3] for p in scene.paths]).clone().requires_grad_()
    alpha = torch.stack([p.fill[3:] for p in scene.paths])
    optimizer = Adam([rgb], lr=lr, betas=(0.9, 0.9), eps=1e-6)
    white = torch.ones(3)
    for _ in tqdm(range(iterations), desc="colour", leave=False, disable=None):
        optimizer.zero_grad()
        loss = mse_loss(composite(cov, torch.cat([rgb, alpha], 1), white), target)
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            rgb.clamp_(0.0, 1.0)
    for path, colour in zip(scene.paths, rgb.detach()):
        path.fill = torch.cat([colour, path.fill[3:]])


class ColourFit(Stage):
    LIBRARIES = ("torch", "numpy", "opencv-contrib-python-headless")

    def fit(self, scene: Scene, image: np.ndarray, quantised: np.ndarray, labels: np.ndarray, palette: np.ndarray,
            alpha: np.ndarray | None = None) -> None:
        """Set the fills of ``scene``'s paths from ``image`` ((H, W, 3) in [0, 1]), its
        ``quantised`` colours (``labels`` into ``palette``) and a transparent input's
        ``alpha`` ((H, W) in [0, 1], None for an opaque one)."""
        raise NotImplementedError

    def __init__(self, k: int = 80, seed: int = 0, svg: dict | None = None):
        from stages.export import ExportSvg

        if k < 1:
            raise UserError(f"color.k must be >= 1, got {k!r}")
        self.k, self.seed = int(k), int(seed)
        self.writer = ExportSvg(**(svg or {}))

    def run(self, scene: dict, image: dict) -> dict:
        from vector.raster import render_layers
        from vector.scene import Scene

        picture = image["image"]
        scene = Scene.from_arrays(scene)
        labels, palette = quantise(picture, self.k, self.seed)
        quantised = palette[labels].astype(np.float32)
        if len(scene):
            self.fit(scene, picture, quantised, labels, palette, image.get("alpha"))
        scene.freeze()
        upto = np.stack([r.numpy() for r in render_layers(scene)]).astype(np.float32)
        return {**scene.to_arrays(), "quantised": quantised, "structure.svg": self.writer.write(scene, image)[0],
                "upto": upto}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        (run_dir / "structure.svg").write_text(artifact["structure.svg"], encoding="utf-8")
        for index, render in enumerate(artifact["upto"]):
            save_png(render, run_dir / "layers" / f"structure_upto_{index}.png")
        return {"structure_paths": int(len(artifact["scene_ids"]))}


class DominantColour(ColourFit):
    """``min_visible``: when less than this share of a path's pixels is visible, its colour
    comes from all its pixels (a few leftover slivers say little about a large shape;
    0 gives the paper's rule exactly). ``flat_min_visible`` (null = ``min_visible``) takes
    its place on flat artwork (``stages.segment.is_flat``), where what a path shows is its
    colour even when it is little: a sheep's silhouette shows only its black outline, 22 %
    of it, around the wool and face in front. ``plain_background`` (an RGB tolerance, null = off):
    the full-canvas background path takes the colour of the image's plain background
    (``stages.images.plain_background``) when it has one. ``mse_iterations_photo``: on a
    photo (not flat artwork) the dominant colours are then fitted to the input by MSE for
    this many Adam steps of ``mse_lr`` (``color=mse``'s fit; 0 = the dominant colours alone,
    the paper): a photo's structure mask spans shading and texture, and its most frequent
    colour is one of them, where the structure alone should draw their mean."""

    VERSION = 3

    def __init__(self, k: int = 80, seed: int = 0, min_visible: float = 0.25, plain_background: float | None = None,
                 flat_min_visible: float | None = None, mse_iterations_photo: int = 0, mse_lr: float = 0.01,
                 svg: dict | None = None):
        super().__init__(k, seed, svg)
        if mse_iterations_photo < 0 or mse_lr <= 0:
            raise UserError("color.mse_iterations_photo must be >= 0 and color.mse_lr > 0")
        self.mse_iterations_photo, self.mse_lr = int(mse_iterations_photo), float(mse_lr)
        for name, value in (("min_visible", min_visible), ("flat_min_visible", flat_min_visible)):
            if value is not None and not 0 <= value <= 1:
                raise UserError(f"color.{name} must be in [0, 1], got {value!r}")
        self.min_visible = float(min_visible)
        self.flat_min_visible = None if flat_min_visible is None else float(flat_min_visible)
        self.plain_background = None if plain_background is None else float(plain_background)

    def fit(self, scene, image, quantised, labels, palette, alpha=None):
        import torch

        from vector.raster import scene_masks

        drawn = scene_masks(scene)
        from stages.segment import flat_or, is_flat

        min_visible = flat_or(image, self.min_visible, self.flat_min_visible)
        plain = np.zeros(drawn.shape[1:], bool)
        if self.plain_background is not None:
            from stages.images import plain_background

            plain = plain_background(image, self.plain_background, alpha=alpha)
        covered_in_front = np.zeros(drawn.shape[1:], bool)
        for k in range(len(scene) - 1, -1, -1):
            visible = drawn[k] & ~covered_in_front
            enough = visible.any() and visible.sum() >= min_visible * drawn[k].sum()
            region = visible if enough else drawn[k]
            if k == 0 and plain.any() and drawn[0].all():
                region = plain  # the full-canvas background path takes the plain background's colour
            if region.any():
                counts = np.bincount(labels[region], minlength=len(palette))
                colour = palette[int(np.argmax(counts))]
            else:
                colour = image.reshape(-1, 3).mean(0)
            scene.paths[k].fill = torch.tensor([*colour, 1.0], dtype=torch.float32)
            covered_in_front |= drawn[k]
        if self.mse_iterations_photo and not is_flat(image):
            fit_fills(scene, image, self.mse_iterations_photo, self.mse_lr)


class MseColour(ColourFit):
    """Optimise RGB fills only (shapes fixed, alpha kept) against the input."""

    VERSION = 2

    def __init__(self, iterations: int = 100, lr: float = 0.01, k: int = 80, seed: int = 0, svg: dict | None = None):
        super().__init__(k, seed, svg)
        if iterations < 0 or lr <= 0:
            raise UserError("color.iterations must be >= 0 and color.lr > 0")
        self.iterations, self.lr = int(iterations), float(lr)

    def fit(self, scene, image, quantised, labels, palette, alpha=None):
        fit_fills(scene, image, self.iterations, self.lr)

"""Between Stage I and Stage II: fit the coloured structure paths to the input itself.

Stage I fits the structure outlines to masks, whose borders fall on whole pixels; the true
edges of the image lie between pixels. Left there, every edge is half a pixel off, and
Stage II spends its paths on one-pixel slivers that patch the seams (white ones along the
background, dark ones along outlines) instead of on detail. A few Adam steps on the
structure paths' points alone (fills kept), against the MSE of their composite with the
input, move each edge onto the image's (not in the paper; ``refit.iterations=0`` skips it).
The points an outline's trace put a pixel beyond the canvas border are held just outside
it, within the prefilter's reach (``keep_in_reach``): there an edge of the image that
crosses the border row partway is fitted too.
``lr_points`` is a step in px at 512. The paths stay frozen for Stage II. Output: the
scene with the moved points, the colour stage's ``quantised`` image, ``refit_shift``
(mean distance a point moved, px).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pipeline import Stage, UserError
from stages.images import check_filter


# px beyond BORDER_PUSH: the control points of a cubic fitted along a run of pushed points
# overshoot it by up to about this much (1.9 px out on the apple); they are still the
# trace's. Points farther out shape a path beyond the canvas and stay free.
OVERSHOOT = 1.5


# The share of a border pixel that a shape held just beyond the border still covers, under
# the rasterizer's prefilter; a viewer covers it in full.
BORDER_COVERAGE = 0.995


def border_reach(radius: float) -> float:
    """How far (px) beyond the canvas border an edge leaves the border pixels covered by
    ``BORDER_COVERAGE`` under a prefilter of half width ``radius`` px: the centre of a border
    pixel, half a pixel in, lies at the distance where smoothstep reaches that coverage
    (``vector.raster``). 0 where the band is too narrow for that (``radius`` of about 0.5)."""
    # The inverse of smoothstep y = 3s^2 - 2s^3 on [0, 1].
    s = 0.5 - math.sin(math.asin(1.0 - 2.0 * BORDER_COVERAGE) / 3.0)
    return max(radius * (2.0 * s - 1.0) - 0.5, 0.0)


def canvas_bounds(points, contours, width: int, height: int) -> list:
    """Where ``keep_in_reach`` holds each path's points (pixels): a (low, high) pair of (K, 2)
    tensors per path. The points inside the canvas or at most ``BORDER_PUSH + OVERSHOOT`` px
    beyond its border are held within ``border_reach`` of it (for the prefilter in force):
    the border pixels stay covered, yet inside the prefilter's band, so that the loss still
    moves an edge there. Other points, and every point of a path covering the whole canvas
    (the backdrop, written as the SVG's background), are free (infinite bounds).
    ``contours`` as ``vector.raster.coverage`` takes them."""
    import torch

    from vector.geometry import BORDER_PUSH
    from vector.raster import coverage, filter_radius

    reach = border_reach(filter_radius())
    bounds = []
    with torch.no_grad():
        cov = coverage(points, width, height, contours=contours)
        for k, p in enumerate(points):
            size = p.new_tensor([width, height])
            beyond = torch.maximum(-p, p - size).amax(1, keepdim=True)
            held = (beyond <= BORDER_PUSH + OVERSHOOT) & (not cov.covers_canvas(k))
            infinite = torch.full_like(p, float("inf"))
            bounds.append((torch.where(held, -reach, -infinite), torch.where(held, size + reach, infinite)))
    return bounds


def keep_in_reach(points, bounds) -> None:
    """Clamp each path's points (pixels) into its ``canvas_bounds``, in place. Traced a pixel
    beyond the border, no pixel sees an edge, and one of the image that crosses the border
    row partway would stay covered in full (Stage II then mends it with slivers)."""
    import torch

    with torch.no_grad():
        for p, (low, high) in zip(points, bounds):
            torch.clamp(p, low, high, out=p)


class StructureRefit(Stage):
    VERSION = 2
    LIBRARIES = ("torch", "numpy")

    def __init__(self, iterations: int = 30, lr_points: float = 0.2, betas=(0.9, 0.9), eps: float = 1e-6,
                 background=(1.0, 1.0, 1.0), device: str = "cpu", filter_radius: float | None = None,
                 filter_radius_photo: float | None = None):
        if iterations < 0 or lr_points <= 0:
            raise UserError("refit.iterations must be >= 0 and refit.lr_points > 0")
        self.filter_radius, self.filter_radius_photo = check_filter(filter_radius, filter_radius_photo, "refit")
        self.iterations, self.lr_points = int(iterations), float(lr_points)
        self.betas, self.eps = tuple(float(b) for b in betas), float(eps)
        self.background, self.device = tuple(float(c) for c in background), device

    def run(self, scene: dict, image: dict) -> dict:
        import torch
        from torch.nn.functional import mse_loss

        from stages.images import length_scale, prefilter_for
        from vector.optim import Adam
        from vector.raster import composite, coverage
        from vector.scene import Scene

        device = torch.device(self.device)
        paths = Scene.from_arrays(scene, device=device)
        start = [p.points.clone() for p in paths.paths]
        if self.iterations and len(paths):
            target = torch.as_tensor(image["image"], device=device)
            background = torch.tensor(self.background, device=device)
            fills = torch.stack([p.fill for p in paths.paths])
            points = [p.points.clone().requires_grad_() for p in paths.paths]
            # lr_points is a step in px at 512, like every length in the config.
            optimizer = Adam(points, lr=self.lr_points * length_scale(image["image"]),
                             betas=self.betas, eps=self.eps)
            with prefilter_for(image["image"], self.filter_radius, self.filter_radius_photo):
                bounds = canvas_bounds(points, [p.contours for p in paths.paths], paths.width, paths.height)
                keep_in_reach(points, bounds)
                for _ in tqdm(range(self.iterations), desc="structure refit", leave=False, disable=None):
                    optimizer.zero_grad()
                    cov = coverage(points, paths.width, paths.height, ids=[p.id for p in paths.paths],
                                   contours=[p.contours for p in paths.paths])
                    loss = mse_loss(composite(cov, fills, background), target)
                    loss.backward()
                    optimizer.step()
                    keep_in_reach(points, bounds)
            for path, moved in zip(paths.paths, points):
                path.points = moved.detach()
        shift = float(np.mean([(p.points - s).norm(dim=1).mean().item() for p, s in zip(paths.paths, start)])) if len(paths) else 0.0
        kept = {"quantised": scene["quantised"]} if "quantised" in scene else {}  # Stage II's error target
        return {**paths.to_arrays(), **kept, "refit_shift": round(shift, 4)}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        return {"refit_shift_px": artifact["refit_shift"]}

"""Between Stage I and Stage II: fit the coloured structure paths to the input itself.

Stage I fits the structure outlines to masks, whose borders fall on whole pixels; the true
edges of the image lie between pixels. Left there, every edge is half a pixel off, and
Stage II spends its paths on one-pixel slivers that patch the seams (white ones along the
background, dark ones along outlines) instead of on detail. A few Adam steps on the
structure paths' points alone (fills kept), against the MSE of their composite with the
input, move each edge onto the image's (not in the paper; ``refit.iterations=0`` skips it).
``lr_points`` is a step in px at 512. The paths stay frozen for Stage II. Output: the
scene with the moved points, the colour stage's ``quantised`` image, ``refit_shift``
(mean distance a point moved, px).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from pipeline import Stage, UserError
from stages.images import check_filter


class StructureRefit(Stage):
    VERSION = 1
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
                for _ in tqdm(range(self.iterations), desc="structure refit", leave=False, disable=None):
                    optimizer.zero_grad()
                    cov = coverage(points, paths.width, paths.height, ids=[p.id for p in paths.paths],
                                   contours=[p.contours for p in paths.paths])
                    loss = mse_loss(composite(cov, fills, background), target)
                    loss.backward()
                    optimizer.step()
            for path, moved in zip(paths.paths, points):
                path.points = moved.detach()
        shift = float(np.mean([(p.points - s).norm(dim=1).mean().item() for p, s in zip(paths.paths, start)])) if len(paths) else 0.0
        kept = {"quantised": scene["quantised"]} if "quantised" in scene else {}  # Stage II's error target
        return {**paths.to_arrays(), **kept, "refit_shift": round(shift, 4)}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        return {"refit_shift_px": artifact["refit_shift"]}

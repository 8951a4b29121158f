"""After the last optimisation: the paths' points and colours fitted once more, in small steps.

Stage I and Stage II each move only their own paths, with steps sized to travel (Stage II:
``visual.lr_points``), and the structure stays frozen while the detail is placed, so the
edges of the finished scene are rarely where one more fit of the whole picture would put
them. A few Adam steps on every path together, about a tenth of a pixel at a time, settle
them (not in the paper; ``polish.iterations=0``, the default, passes the scene on untouched).

``against`` picks the picture whose error is fitted:
- ``viewer``: the SVG as a viewer draws it (resvg, the picture ``svg_mse`` scores), with
  the gradient of this project's rasterizer standing in for the viewer's (which has none):
  each step the rasterizer's render is pulled by the viewer's error, ``d/dp sum(render *
  (viewer - input))``. The two draw anti-aliased edges differently (resvg rounds an edge's
  coverage to quarters of a pixel), and a fit of the rasterizer's own picture places edges
  where the rasterizer, not the viewer, matches the input;
- ``raster``: the rasterizer's own render, as every other stage fits.

``paths``: ``all`` moves every path's points; ``structure`` only the structure paths'
(a scene without any, a baseline's, moves all), so that the detail paths stay where Stage
II placed them, inside their objects; every path's colour is fitted either way.

The scene of lowest error among those the steps pass through is kept, the one it started
from included, so the error measured ``against`` never rises. A path covering the whole
canvas (the backdrop, which the SVG writes as its background) keeps its points.
``lr_points`` is a step in px at 512. Output: the input scene with the points and fills
moved, and ``polish`` (``before`` and ``after``, the error measured ``against``; ``step``,
the step whose scene was kept).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from pipeline import Stage, UserError
from stages.images import check_filter


class Polish(Stage):
    VERSION = 1
    LIBRARIES = ("torch", "numpy", "resvg-py")

    def __init__(self, iterations: int = 0, against: str = "viewer", paths: str = "structure", lr_points: float = 0.1,
                 lr_colours: float = 0.002, betas=(0.9, 0.9), eps: float = 1e-6, background=(1.0, 1.0, 1.0),
                 fill_rule: str = "nonzero", device: str = "cpu", filter_radius: float | None = None,
                 filter_radius_photo: float | None = None):
        if iterations < 0 or lr_points <= 0 or lr_colours < 0:
            raise UserError("polish.iterations must be >= 0, polish.lr_points > 0 and polish.lr_colours >= 0")
        if against not in ("viewer", "raster"):
            raise UserError(f"polish.against must be viewer or raster, got {against!r}")
        self.filter_radius, self.filter_radius_photo = check_filter(filter_radius, filter_radius_photo, "polish")
        if paths not in ("all", "structure"):
            raise UserError(f"polish.paths must be all or structure, got {paths!r}")
        self.iterations, self.against, self.paths = int(iterations), against, paths
        self.lr_points, self.lr_colours = float(lr_points), float(lr_colours)
        self.betas, self.eps = tuple(float(b) for b in betas), float(eps)
        self.background, self.fill_rule, self.device = tuple(float(c) for c in background), fill_rule, device

    def viewer_picture(self, scene) -> np.ndarray:
        """(H, W, 3) float64 in [0, 1]: ``scene`` written as ``export`` writes it, drawn by resvg."""
        from stages.objects import draw_svg
        from vector.svg import split_backdrop, to_svg

        drawn, background = split_backdrop(scene, self.background, self.fill_rule)
        return draw_svg(to_svg(drawn, background, self.fill_rule), scene.width, scene.height, background)

    def run(self, scene: dict, image: dict) -> dict:
        import torch

        from stages.images import length_scale, prefilter_for
        from vector.optim import Adam
        from vector.raster import composite, coverage
        from vector.scene import Scene

        device = torch.device(self.device)
        paths = Scene.from_arrays(scene, device=device)
        if not self.iterations or not len(paths):
            return scene
        picture = image["image"]
        target = torch.as_tensor(picture, device=device)
        background = torch.tensor(self.background, device=device)
        ids, contours = [p.id for p in paths.paths], [p.contours for p in paths.paths]
        with prefilter_for(picture, self.filter_radius, self.filter_radius_photo):
            with torch.no_grad():
                cov = coverage([p.points for p in paths.paths], paths.width, paths.height, ids=ids, contours=contours)
                roles = {p.role for p in paths.paths}
                # A scene without structure paths (a baseline's) moves all of its paths.
                moved = roles if self.paths == "all" or "structure" not in roles else {"structure"}
                moving = [p.role in moved and not cov.covers_canvas(k) for k, p in enumerate(paths.paths)]
            points = [p.points.clone().requires_grad_(move) for p, move in zip(paths.paths, moving)]
            fills = [p.fill.clone().requires_grad_() for p in paths.paths]
            groups = [{"params": [p for p, move in zip(points, moving) if move],
                       "lr": self.lr_points * length_scale(picture)},
                      {"params": fills, "lr": self.lr_colours}]
            optimizer = Adam([g for g in groups if g["params"]], betas=self.betas, eps=self.eps)
            errors, best = [], None
            for step in tqdm(range(self.iterations + 1), desc="polish", leave=False, disable=None):
                optimizer.zero_grad()
                render = composite(coverage(points, paths.width, paths.height, ids=ids, contours=contours),
                                   torch.stack(fills), background)
                if self.against == "viewer":
                    for path, p, f in zip(paths.paths, points, fills):
                        path.points, path.fill = p.detach(), f.detach()
                    seen = torch.as_tensor(self.viewer_picture(paths), dtype=render.dtype, device=device)
                else:
                    seen = render.detach()
                residual = seen - target
                errors.append(float(residual.double().pow(2).mean()))
                if best is None or errors[-1] < errors[best[0]]:
                    best = (step, [p.detach().clone() for p in points], [f.detach().clone() for f in fills])
                if step == self.iterations:
                    break
                # The gradient of the mean squared error of ``seen``, taken through the render.
                (render * residual).sum().mul(2.0 / residual.numel()).backward()
                optimizer.step()
                with torch.no_grad():
                    for f in fills:
                        f.clamp_(0.0, 1.0)
        step, kept_points, kept_fills = best
        for path, p, f in zip(paths.paths, kept_points, kept_fills):
            path.points, path.fill = p, f
        arrays = paths.to_arrays()
        passed = {key: value for key, value in scene.items() if key not in arrays}  # what the scene's stage said
        return {**passed, **arrays,
                "polish": {"before": float(f"{errors[0]:.6g}"), "after": float(f"{errors[step]:.6g}"), "step": step}}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        return {"polish": artifact["polish"]} if "polish" in artifact else {}

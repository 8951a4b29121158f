"""Analytic test shapes as closed cubic paths (pixels)."""
from __future__ import annotations

import math

import torch

from vector.geometry import circle_points, polygon_to_points


def disc(cx: float, cy: float, r: float, segments: int = 8) -> torch.Tensor:
    return circle_points(cx, cy, r, segments)


def square(x0: float, y0: float, side: float) -> torch.Tensor:
    return polygon_to_points([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]])


def star(cx: float, cy: float, r: float, n: int, seed: int = 0, dtype=torch.float32) -> torch.Tensor:
    """A wobbly star-shaped closed path of ``n`` curved segments."""
    g = torch.Generator().manual_seed(seed)
    angles = torch.arange(n) * 2 * math.pi / n
    radii = r * (0.6 + 0.4 * torch.rand(n, generator=g))
    anchors = torch.stack([cx + radii * torch.cos(angles), cy + radii * torch.sin(angles)], 1)
    following = torch.roll(anchors, -1, 0)
    c1 = anchors + (following - anchors) / 3 + torch.randn(n, 2, generator=g)
    c2 = anchors + (following - anchors) * 2 / 3 + torch.randn(n, 2, generator=g)
    return torch.stack([anchors, c1, c2], 1).reshape(-1, 2).to(dtype)

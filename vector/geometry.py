"""Geometry helpers that build closed cubic Bezier paths ((3S, 2) points, pixels)."""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np
import torch


def polygon_to_points(vertices: Iterable) -> torch.Tensor:
    """Closed polygon (V, 2) pixels -> (3V, 2) cubic points, each edge a straight segment.

    The inner controls sit at 1/3 and 2/3 of every edge, so the path draws the polygon.
    """
    vertices = torch.as_tensor(np.asarray(vertices, dtype=np.float32))
    following = torch.roll(vertices, -1, dims=0)
    first = vertices + (following - vertices) / 3.0
    second = vertices + (following - vertices) * (2.0 / 3.0)
    return torch.stack([vertices, first, second], dim=1).reshape(-1, 2)


def circle_points(cx: float, cy: float, r: float, segments: int = 4) -> torch.Tensor:
    """A circle of radius ``r`` pixels as ``segments`` cubic arcs with tangent handles.

    The handle length 4/3 tan(pi / 2S) r makes each arc meet the circle at its ends and
    middle.
    """
    handle = 4.0 / 3.0 * math.tan(math.pi / (2 * segments)) * r
    rows = []
    for i in range(segments):
        a, b = 2 * math.pi * i / segments, 2 * math.pi * (i + 1) / segments
        p0 = (cx + r * math.cos(a), cy + r * math.sin(a))
        p1 = (cx + r * math.cos(b), cy + r * math.sin(b))
        rows += [p0, (p0[0] - handle * math.sin(a), p0[1] + handle * math.cos(a)),
                 (p1[0] + handle * math.sin(b), p1[1] - handle * math.cos(b))]
    return torch.tensor(rows, dtype=torch.float32)

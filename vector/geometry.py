"""Geometry helpers that build closed cubic Bezier paths ((3S, 2) points, pixels)."""
from __future__ import annotations

import math
from typing import Iterable

import cv2
import numpy as np
import torch

# px: how far beyond the canvas border an outline traced from a mask that reaches the border
# is put, so that a viewer covers the border pixels fully. No pixel sees an edge there, so
# an optimisation cannot move it (the refit brings it back within reach: stages.refit).
BORDER_PUSH = 1.0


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


def _bridge_pieces(mask: np.ndarray, width: int) -> np.ndarray:
    """Join the 8-connected pieces of ``mask`` with ``width`` px lines between closest points."""
    from scipy.spatial import cKDTree

    mask = mask.copy()
    for _ in range(256):
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if len(contours) <= 1:
            break
        contours = sorted(contours, key=lambda c: -cv2.contourArea(c) - len(c))
        main = contours[0].reshape(-1, 2)
        tree = cKDTree(main)
        best = None
        for other in contours[1:]:
            points = other.reshape(-1, 2)
            distance, index = tree.query(points)
            k = int(np.argmin(distance))
            if best is None or distance[k] < best[0]:
                best = (distance[k], tuple(int(v) for v in main[index[k]]), tuple(int(v) for v in points[k]))
        cv2.line(mask, best[1], best[2], 1, thickness=width)
    return mask


def _slit_holes(mask: np.ndarray) -> np.ndarray:
    """Cut every hole open to the outside with a 4-connected 1 px line, so that the outer
    contour runs around the holes (the mask stays in one piece)."""
    from scipy import ndimage

    mask = mask.copy()
    for _ in range(256):
        empty = mask == 0
        # Pad with empty pixels: the outside is the component of the padded border.
        labels = ndimage.label(np.pad(empty, 1, constant_values=True))[0]
        outside = (labels == labels[0, 0])[1:-1, 1:-1]
        holes = empty & ~outside
        if not holes.any():
            break
        distance, (rows, cols) = ndimage.distance_transform_edt(~outside, return_indices=True)
        distance = np.where(holes, distance, np.inf)
        y, x = np.unravel_index(int(np.argmin(distance)), distance.shape)
        cv2.line(mask, (int(x), int(y)), (int(cols[y, x]), int(rows[y, x])), 0, thickness=1, lineType=4)
    return mask


def outline_mask(mask: np.ndarray, bridge_width: int) -> tuple[np.ndarray, tuple[int, int]]:
    """The part of a non-empty uint8 (H, W) mask whose outer boundary outlines it: its
    pieces joined (``_bridge_pieces``) and its holes slit open (``_slit_holes``), in the
    mask's box widened by the bridges' reach (clipped to the canvas). Returns that crop and
    the canvas pixel (x, y) of its first pixel. Both steps label and measure the whole
    array they get, once per piece or hole: on the box, not the canvas, a small region
    costs what its size says."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    margin = bridge_width + 1
    height, width = mask.shape
    top, bottom = max(int(rows[0]) - margin, 0), min(int(rows[-1]) + margin + 1, height)
    left, right = max(int(cols[0]) - margin, 0), min(int(cols[-1]) + margin + 1, width)
    return _slit_holes(_bridge_pieces(mask[top:bottom, left:right], bridge_width)), (left, top)


def mask_to_polygon(mask: np.ndarray, epsilon: float, bridge_width: int = 3) -> np.ndarray:
    """One closed polygon (V >= 3, 2) in pixels that outlines a boolean (H, W) mask.

    Pieces are joined by ``bridge_width`` px lines between their closest points, holes are
    slit open to the outside, the outer boundary is traced and simplified by Douglas-Peucker
    with tolerance ``epsilon`` px. Vertices sit on boundary pixel centres; those on the
    canvas border are pushed ``BORDER_PUSH`` px beyond it, so a mask that reaches the border
    covers the border pixels fully. Raises ``ValueError`` for an empty mask.
    """
    mask = np.ascontiguousarray(mask, dtype=np.uint8)
    if not mask.any():
        raise ValueError("cannot outline an empty mask")
    height, width = mask.shape
    joined, origin = outline_mask(mask, bridge_width)
    contours, _ = cv2.findContours(joined, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=origin)
    contour = max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    polygon = cv2.approxPolyDP(contour, float(epsilon), True).reshape(-1, 2).astype(np.float64)
    if len(polygon) >= 3 and abs(_signed_area(polygon)) > 0.5:
        # The trace runs through boundary pixel centres, half a pixel inside the edge.
        vertices = offset_polygon(polygon, 0.5) + 0.5
    else:
        # A sliver or a dot: its minimal box over whole pixels.
        (cx, cy), (w, h), angle = cv2.minAreaRect(contour.reshape(-1, 2).astype(np.float32))
        vertices = cv2.boxPoints(((cx, cy), (w + 1.0, h + 1.0), angle)).astype(np.float64) + 0.5
    x, y = vertices[:, 0], vertices[:, 1]
    x[x <= 0.5] = -BORDER_PUSH
    x[x >= width - 0.5] = width + BORDER_PUSH
    y[y <= 0.5] = -BORDER_PUSH
    y[y >= height - 0.5] = height + BORDER_PUSH
    return vertices


def _signed_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def offset_polygon(polygon: np.ndarray, distance: float) -> np.ndarray:
    """Move every edge of a closed polygon (V, 2) outward by ``distance`` px (mitred
    corners, miters capped at twice the distance so spikes stay bounded)."""
    polygon = np.asarray(polygon, dtype=np.float64)
    edges = np.roll(polygon, -1, axis=0) - polygon
    lengths = np.linalg.norm(edges, axis=1, keepdims=True)
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.maximum(lengths, 1e-12)
    if _signed_area(polygon) < 0:
        normals = -normals
    before, after = np.roll(normals, 1, axis=0), normals  # edges into and out of each vertex
    miter = (before + after) / np.maximum(1.0 + np.sum(before * after, axis=1, keepdims=True), 1e-6)
    size = np.linalg.norm(miter, axis=1, keepdims=True)
    miter = np.where(size > 2.0, miter * (2.0 / np.maximum(size, 1e-12)), miter)
    return polygon + distance * miter


def _sine(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Sine of the angle from vectors ``a`` to ``b`` (rows of (S, 2)); 0 for a null vector."""
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return cross / (a.norm(dim=1) * b.norm(dim=1)).clamp_min(1e-9)


def crossing_penalty(points: torch.Tensor, contours: list[int] | None = None) -> torch.Tensor:
    """LIVE's Xing loss of one closed path ((3S, 2) points), a differentiable scalar >= 0.

    For each cubic segment with control points A, B, C, D: when the handle AB turns one way
    into BC, the end handle CD must not point back across AB (the sine from AB to CD keeps
    the sign of the sine from AB to BC); otherwise the segment loops over itself. The penalty
    is how far that sine has the wrong sign, averaged over the segments. ``contours`` lists
    the segments of each closed contour (None: one contour).
    """
    sizes = contours or [points.shape[0] // 3]
    starts, ends = points[0::3], []
    first = 0
    for size in sizes:  # D of a segment is the start of the next one in its own contour
        ends.append(torch.roll(starts[first:first + size], -1, dims=0))
        first += size
    start, handle_in, handle_out, end = starts, points[1::3], points[2::3], torch.cat(ends)
    ab, bc, cd = handle_in - start, handle_out - handle_in, end - handle_out
    turn = _sine(ab, bc) >= 0
    across = _sine(ab, cd)
    return torch.where(turn, torch.relu(-across), torch.relu(across)).mean()

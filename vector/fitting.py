"""Smooth outlines: cubic Bezier curves fitted to a mask's boundary, corners kept.

The boundary is traced at sub-pixel precision (marching squares at the 0.5 level, so it
runs along pixel edges and cuts the staircase's steps diagonally), split at its corners
(points where the outline turns sharply over a few pixels), each run between corners is
lightly smoothed and fitted by Schneider's method ("An algorithm for automatically fitting
digitized curves", Graphics Gems, 1990): one cubic per run with the run's end tangents,
least squares on a chord-length parameter refined by Newton steps, split at the worst
point until every point lies within the tolerance. Joints between two runs of a smooth
outline share their tangent, so a disc has no kink.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from vector.geometry import BORDER_PUSH


def _closed_contour(mask: np.ndarray, origin: tuple[int, int] = (0, 0), canvas: tuple[int, int] | None = None) -> np.ndarray:
    """The longest closed boundary of a boolean mask as (K, 2) x, y pixel points (a pixel's
    centre at +0.5), points on the canvas border pushed ``BORDER_PUSH`` px beyond it so that
    the border pixels are covered fully. The mask may be a crop of the canvas: ``origin`` is
    the canvas pixel (x, y) of its first pixel and ``canvas`` the canvas's (H, W)."""
    from skimage.measure import find_contours

    height, width = canvas if canvas is not None else mask.shape
    contours = find_contours(np.pad(mask.astype(np.float32), 1), 0.5)
    contour = max(contours, key=len)[:-1]  # find_contours repeats the first point at the end
    points = np.stack([contour[:, 1] - 0.5 + origin[0], contour[:, 0] - 0.5 + origin[1]], axis=1)
    x, y = points[:, 0], points[:, 1]
    x[x <= 0.01] = -BORDER_PUSH
    x[x >= width - 0.01] = width + BORDER_PUSH
    y[y <= 0.01] = -BORDER_PUSH
    y[y >= height - 0.01] = height + BORDER_PUSH
    if _area(points) < 0:  # one orientation for every outline
        points = points[::-1].copy()
    return points


def _area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    """A closed polyline resampled at even arc-length steps of about ``step`` px."""
    closed = np.vstack([points, points[:1]])
    lengths = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    total = float(lengths.sum())
    count = max(8, int(round(total / step)))
    at = np.concatenate([[0.0], np.cumsum(lengths)])
    samples = np.linspace(0.0, total, count, endpoint=False)
    return np.stack([np.interp(samples, at, closed[:, 0]), np.interp(samples, at, closed[:, 1])], axis=1)


def find_corners(points: np.ndarray, reach: int = 3, angle: float = 125.0) -> list[int]:
    """Indices of the corners of a closed, evenly sampled polyline: points where the angle
    between the chords to the points ``reach`` steps behind and ahead is below ``angle``
    degrees (180 = straight), the sharpest of each cluster."""
    count = len(points)
    if count < 2 * reach + 2:
        return []
    behind = np.roll(points, reach, axis=0) - points
    ahead = np.roll(points, -reach, axis=0) - points
    cosine = np.sum(behind * ahead, axis=1) / np.maximum(np.linalg.norm(behind, axis=1) * np.linalg.norm(ahead, axis=1), 1e-9)
    opening = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    corners = []
    taken = np.zeros(count, bool)  # within ``reach`` steps of a corner, around the loop
    for index in np.argsort(opening):
        if opening[index] >= angle:
            break
        if not taken[index]:
            corners.append(int(index))
            taken[np.arange(index - reach, index + reach + 1) % count] = True
    return sorted(corners)


def _intersection(a0, a1, b0, b1) -> np.ndarray | None:
    """Where the line through a0, a1 meets the line through b0, b1 (None when parallel)."""
    da, db = a1 - a0, b1 - b0
    cross = da[0] * db[1] - da[1] * db[0]
    if abs(cross) < 1e-9:
        return None
    s = ((b0 - a0)[0] * db[1] - (b0 - a0)[1] * db[0]) / cross
    return a0 + s * da


def _sharpen(points: np.ndarray, index: int, reach: int = 3) -> np.ndarray:
    """A corner's true position: the marching-squares trace cuts a pixel corner diagonally,
    so the meeting point of the straight lines that arrive at it is used instead, when it
    lies within two pixels of the traced point."""
    count = len(points)
    at = lambda k: points[(index + k) % count]  # noqa: E731
    meet = _intersection(at(-2 * reach), at(-reach), at(2 * reach), at(reach))
    if meet is None or np.linalg.norm(meet - points[index]) > 2.0:
        return points[index]
    return meet


def _smooth_run(run: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along an open run, its two end points fixed."""
    if sigma <= 0 or len(run) < 5:
        return run
    radius = max(1, int(3 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate([2 * run[:1] - run[radius:0:-1], run, 2 * run[-1:] - run[-2:-radius - 2:-1]])
    smooth = np.stack([np.convolve(padded[:, c], kernel, mode="valid") for c in range(2)], axis=1)
    smooth[0], smooth[-1] = run[0], run[-1]
    return smooth


def _bezier(control: np.ndarray, t: np.ndarray) -> np.ndarray:
    s = 1 - t
    return (s ** 3)[:, None] * control[0] + (3 * s * s * t)[:, None] * control[1] \
        + (3 * s * t * t)[:, None] * control[2] + (t ** 3)[:, None] * control[3]


def _fit_one(points: np.ndarray, t: np.ndarray, tangent_start: np.ndarray, tangent_end: np.ndarray) -> np.ndarray:
    """The cubic from points[0] to points[-1] leaving along ``tangent_start`` and arriving
    along ``-tangent_end`` whose handle lengths fit ``points`` at parameters ``t`` best."""
    first, last = points[0], points[-1]
    s = 1 - t
    # The basis of each handle times its tangent: the normal equations' sums factor into
    # dot products of the (K,) bases, which is far cheaper than summing (K, 2) products.
    b1, b2 = 3 * s * s * t, 3 * s * t * t
    rest = points - np.outer(s ** 3 + b1, first) - np.outer(b2 + t ** 3, last)
    c11 = float(b1 @ b1) * float(tangent_start @ tangent_start)
    c12 = float(b1 @ b2) * float(tangent_start @ tangent_end)
    c22 = float(b2 @ b2) * float(tangent_end @ tangent_end)
    x1, x2 = float(b1 @ (rest @ tangent_start)), float(b2 @ (rest @ tangent_end))
    chord = float(np.linalg.norm(last - first))
    determinant = c11 * c22 - c12 * c12
    alpha = ((c22 * x1 - c12 * x2) / determinant, (c11 * x2 - c12 * x1) / determinant) if determinant != 0 else (math.nan, math.nan)
    if not all(map(math.isfinite, alpha)) or min(alpha) < 1e-6 * max(chord, 1e-9) or max(alpha) > 2 * max(chord, 1.0):
        alpha = (chord / 3, chord / 3)  # a singular or degenerate solve: Schneider's fallback
    return np.stack([first, first + alpha[0] * tangent_start, last + alpha[1] * tangent_end, last])


def _newton(control: np.ndarray, points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """One Newton-Raphson step on each parameter towards the nearest curve point."""
    d1 = 3 * np.diff(control, axis=0)
    d2 = 2 * np.diff(d1, axis=0)
    s = 1 - t
    point = _bezier(control, t)
    first = (s * s)[:, None] * d1[0] + (2 * s * t)[:, None] * d1[1] + (t * t)[:, None] * d1[2]
    second = s[:, None] * d2[0] + t[:, None] * d2[1]
    offset = point - points
    numerator = np.sum(offset * first, axis=1)
    denominator = np.sum(first * first, axis=1) + np.sum(offset * second, axis=1)
    step = np.where(np.abs(denominator) > 1e-12, numerator / np.where(denominator == 0, 1, denominator), 0.0)
    return np.clip(t - step, 0.0, 1.0)


def _unit(vector: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector / norm if norm > 1e-12 else np.array([1.0, 0.0])


def fit_run(points: np.ndarray, tangent_start: np.ndarray, tangent_end: np.ndarray, tolerance: float,
            depth: int = 0) -> list[np.ndarray]:
    """Cubics (each (4, 2)) through an open run of points, within ``tolerance`` px."""
    if len(points) <= 2:
        chord = points[-1] - points[0]
        return [np.stack([points[0], points[0] + chord / 3, points[-1] - chord / 3, points[-1]])]
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    t = lengths / max(lengths[-1], 1e-12)
    control = _fit_one(points, t, tangent_start, tangent_end)
    for _ in range(4):
        errors = np.linalg.norm(_bezier(control, t) - points, axis=1)
        if errors.max() <= tolerance:
            return [control]
        t = _newton(control, points, t)
        control = _fit_one(points, t, tangent_start, tangent_end)
    errors = np.linalg.norm(_bezier(control, t) - points, axis=1)
    if errors.max() <= tolerance or depth > 12 or len(points) < 4:
        return [control]
    split = int(np.clip(np.argmax(errors[1:-1]) + 1, 1, len(points) - 2))
    middle = _unit(points[split - 1] - points[split + 1])  # pointing back along the run
    return fit_run(points[:split + 1], tangent_start, middle, tolerance, depth + 1) \
        + fit_run(points[split:], -middle, tangent_end, tolerance, depth + 1)


def fit_outline(points: np.ndarray, tolerance: float, corner_angle: float = 125.0, step: float = 1.0,
                smoothing: float = 1.0) -> np.ndarray:
    """Cubic Bezier outline (S, 4, 2) of a closed polyline (K, 2) in pixels.

    ``tolerance``: the largest distance of the smoothed boundary from the curve, px;
    ``corner_angle``: sharper turns than this (degrees, over 3 steps) stay corners;
    ``step``: resampling step, px; ``smoothing``: Gaussian sigma along the boundary, in steps.
    """
    points = _resample(points, step)
    count = len(points)
    corners = find_corners(points, angle=corner_angle)
    for index in corners:
        points[index] = _sharpen(points, index)
    smooth_joint = not corners
    if smooth_joint:  # no corner: two runs joined with a shared tangent
        corners = [0, count // 2]
    reach = 2

    def tangent_at(index: int) -> np.ndarray:  # along the outline, from its neighbours
        return _unit(points[(index + reach) % count] - points[(index - reach) % count])

    curves = []
    for k, start in enumerate(corners):
        end = corners[(k + 1) % len(corners)]
        run = _smooth_run(points[np.arange(start, end + (count if end <= start else 0) + 1) % count], smoothing)
        if smooth_joint:
            tangent_start, tangent_end = tangent_at(start), -tangent_at(end)
        else:
            tangent_start = _unit(run[min(reach, len(run) - 1)] - run[0])
            tangent_end = _unit(run[max(len(run) - 1 - reach, 0)] - run[-1])
        curves += fit_run(run, tangent_start, tangent_end, tolerance)
    return np.stack(curves)


def curves_to_points(curves: np.ndarray) -> torch.Tensor:
    """(S, 4, 2) closed chain of cubics -> the scene's (3S, 2) points (start, two handles)."""
    return torch.as_tensor(np.ascontiguousarray(curves[:, :3].reshape(-1, 2)), dtype=torch.float32)


def mask_to_curves(mask: np.ndarray, tolerance: float, bridge_width: int = 3, corner_angle: float = 125.0) -> torch.Tensor:
    """A boolean (H, W) mask's outline as a closed cubic path (3S, 2), pixels: pieces
    bridged and holes slit open as for the polygon outline (``vector.geometry``), then
    fitted within ``tolerance`` px with its corners kept. Raises ValueError when empty."""
    from vector.geometry import outline_mask

    mask = np.ascontiguousarray(mask, dtype=np.uint8)
    if not mask.any():
        raise ValueError("cannot outline an empty mask")
    joined, origin = outline_mask(mask, bridge_width)
    contour = _closed_contour(joined.astype(bool), origin, mask.shape)
    if len(contour) < 4 or abs(_area(contour)) < 1.0:
        from vector.geometry import mask_to_polygon, polygon_to_points

        return polygon_to_points(mask_to_polygon(mask, 1.0, bridge_width))  # a dot: its pixel box
    return curves_to_points(fit_outline(contour, tolerance, corner_angle))

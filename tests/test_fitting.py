"""Cubic outlines fitted to masks: few segments, close to the shape, corners kept."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.init_paths import trace_path
from vector.fitting import find_corners, mask_to_curves
from vector.raster import render


def curve_samples(points: torch.Tensor, per_segment: int = 64) -> np.ndarray:
    """Points along the closed cubic path (3S, 2)."""
    p = points.numpy().reshape(-1, 3, 2)
    t = np.linspace(0, 1, per_segment, endpoint=False)[:, None]
    samples = []
    for k in range(len(p)):
        a, b, c, d = p[k, 0], p[k, 1], p[k, 2], p[(k + 1) % len(p), 0]
        samples.append((1 - t) ** 3 * a + 3 * (1 - t) ** 2 * t * b + 3 * (1 - t) * t ** 2 * c + t ** 3 * d)
    return np.concatenate(samples)


def disc_mask(size=64, cx=32.0, cy=30.0, r=20.0):
    rows, cols = np.mgrid[:size, :size]
    return (cols + 0.5 - cx) ** 2 + (rows + 0.5 - cy) ** 2 < r ** 2


@pytest.mark.parametrize("radius", [8.0, 20.0, 27.0])
def test_a_disc_becomes_a_few_segments_within_half_a_pixel(radius):
    points = mask_to_curves(disc_mask(r=radius, cx=32, cy=32), tolerance=0.5)
    assert points.shape[0] // 3 <= 8
    samples = curve_samples(points)
    assert np.abs(np.hypot(samples[:, 0] - 32, samples[:, 1] - 32) - radius).max() <= 0.5


def test_a_square_keeps_its_four_corners():
    mask = np.zeros((64, 64), bool)
    mask[10:50, 12:52] = True
    points = mask_to_curves(mask, tolerance=0.5)
    anchors = points[::3].numpy()
    assert len(anchors) == 4
    expected = {(12.0, 10.0), (52.0, 10.0), (52.0, 50.0), (12.0, 50.0)}
    assert {tuple(np.round(a, 3)) for a in anchors} == expected
    # The path draws the square: its render covers exactly the mask's pixels.
    image = render([points], torch.tensor([[0.0, 0.0, 0.0, 1.0]]), 64, 64).numpy()[..., 0]
    np.testing.assert_array_equal(image < 0.5, mask)


def test_a_rotated_rectangle_has_four_corners_and_a_disc_none():
    rows, cols = np.mgrid[:96, :96] + 0.5
    u = (cols - 48) * np.cos(0.5) + (rows - 48) * np.sin(0.5)
    v = -(cols - 48) * np.sin(0.5) + (rows - 48) * np.cos(0.5)
    points = mask_to_curves((np.abs(u) < 30) & (np.abs(v) < 14), tolerance=1.0)
    assert 4 <= points.shape[0] // 3 <= 8
    from vector.fitting import _closed_contour, _resample

    assert find_corners(_resample(_closed_contour(disc_mask(96, 48, 48, 30)), 1.0)) == []


def test_curves_cover_the_mask_like_the_polygon_outline():
    # An L shape with a hole and a second piece: bridged, slit, traced either way.
    mask = np.zeros((48, 48), bool)
    mask[4:40, 4:16] = True
    mask[28:40, 4:36] = True
    mask[8:14, 8:12] = False
    mask[4:10, 30:40] = True
    for outline in ("polygon", "curves"):
        points = trace_path(mask, 1.0, 1.0, outline, 0.5)
        drawn = render([points], torch.tensor([[0.0, 0.0, 0.0, 1.0]]), 48, 48).numpy()[..., 0] < 0.5
        assert (drawn & mask).sum() / (drawn | mask).sum() > 0.9, outline
    # On a curved outline the fit needs far fewer segments than the polygon at the same tolerance.
    disc = disc_mask(r=25.0, cx=32, cy=32)
    assert 3 * trace_path(disc, 0.5, 1.0, "curves", 0.5).shape[0] < trace_path(disc, 0.5, 1.0, "polygon", 0.5).shape[0]


@pytest.mark.parametrize("shift", [(0, 0), (14, 20), (30, 33)])
def test_outlining_a_crop_joins_and_slits_as_on_the_whole_canvas(shift):
    # Pieces, a hole and (shifted to the far corner) the canvas border: the box crop must
    # give the canvas' own result, pixel for pixel, once pasted back.
    from vector.geometry import _bridge_pieces, _slit_holes, outline_mask

    mask = np.zeros((48, 48), np.uint8)
    dy, dx = shift
    mask[dy + 2: dy + 14, dx + 1: dx + 12] = 1
    mask[dy + 5: dy + 9, dx + 4: dx + 8] = 0
    mask[dy + 4: dy + 8, dx + 14: dx + 15] = 1
    whole = _slit_holes(_bridge_pieces(mask, 3))
    crop, (left, top) = outline_mask(mask, 3)
    pasted = np.zeros_like(mask)
    pasted[top: top + crop.shape[0], left: left + crop.shape[1]] = crop
    np.testing.assert_array_equal(pasted, whole)
    assert crop.shape[0] * crop.shape[1] < mask.size / 2

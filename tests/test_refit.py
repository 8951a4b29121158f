"""The structure refit moves coloured structure edges onto the input's, and only them."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from shapes import square
from stages.refit import StructureRefit
from vector.geometry import polygon_to_points
from vector.raster import render_scene
from vector.scene import Scene


def traced_square(size: int, corner: float, side: float):
    """A blue square at (corner + 0.5) px of ``side`` on white, and the frozen structure scene
    that traced it pixel-aligned (half a pixel too big): (arrays, target image, traced scene)."""
    target_scene = Scene(size, size)
    target_scene.append(square(-1, -1, size + 2), (1.0, 1.0, 1.0, 1.0), layer=0)
    target_scene.append(square(corner + 0.5, corner + 0.5, side), (0.2, 0.3, 0.7, 1.0), layer=1)
    target = render_scene(target_scene).detach().numpy()
    traced = target_scene.clone()
    traced.paths[1].points = square(corner, corner, side + 1.0)
    traced.freeze()
    return {**traced.to_arrays(), "quantised": target}, target, traced


def test_refit_moves_an_edge_half_a_pixel_onto_the_image():
    arrays, target, traced = traced_square(48, 12.0, 20.0)
    out = StructureRefit(iterations=40, lr_points=0.4).run(scene=arrays, image={"image": target})
    fitted = Scene.from_arrays(out)
    error = lambda scene: float(((render_scene(scene).detach().numpy() - target) ** 2).mean())  # noqa: E731
    assert error(fitted) < 0.3 * error(traced)
    assert all(p.frozen for p in fitted.paths) and np.array_equal(out["quantised"], target)
    for before, after in zip(traced.paths, fitted.paths):
        assert torch.equal(before.fill, after.fill)
    assert 0 < out["refit_shift"] < 1.0
    untouched = StructureRefit(iterations=0).run(scene=arrays, image={"image": target})
    assert all(torch.equal(a.points, b.points) for a, b in zip(Scene.from_arrays(untouched).paths, traced.paths))


def test_the_prefilter_widens_with_the_canvas_up_to_512_px_on_photos_only():
    from stages.images import prefilter_for
    from vector.raster import filter_radius

    photo = np.random.default_rng(0).random((64, 64, 3))
    flat = np.zeros((64, 64, 3))
    flat[:, 32:] = 1.0

    def radius(image, side, photo_radius=1.2):
        with prefilter_for(image, 0.6, photo_radius, side):
            return filter_radius()

    assert [radius(photo, side) for side in (128, 256, 384, 512, 1024)] == pytest.approx([0.6, 0.6, 0.9, 1.2, 1.2])
    assert radius(flat, 512) == radius(flat, 1024) == 0.6
    assert radius(photo, 512, None) == 0.6
    assert radius(photo, None) == 0.6  # the image's own side, 64 px


def test_the_refit_optimises_under_its_prefilter():
    arrays, target, _ = traced_square(32, 8.0, 14.0)
    moved = [StructureRefit(iterations=10, lr_points=0.4, filter_radius=r).run(scene=arrays, image={"image": target})
             for r in (None, 0.6, 2.0)]
    assert np.array_equal(moved[0]["scene_points"], moved[1]["scene_points"])
    assert not np.allclose(moved[1]["scene_points"], moved[2]["scene_points"])


def test_the_refit_reaches_an_edge_that_crosses_the_border_row_partway():
    """A mask that reaches the canvas border is traced a pixel beyond it, where no pixel sees
    the edge; where the image's edge lies inside the border row the refit must still move it
    there, and keep the border pixels that the shape covers fully covered."""
    size = 32
    rectangle = lambda x0, y0, x1, y1: polygon_to_points([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])  # noqa: E731
    image = Scene(size, size)
    image.append(square(-1, -1, size + 2), (1.0, 1.0, 1.0, 1.0), layer=0)
    # From the left border (covered in full) to 0.4 px short of the bottom one.
    image.append(rectangle(-1.0, 12.0, 20.0, size - 0.4), (0.2, 0.3, 0.7, 1.0), layer=1)
    target = render_scene(image).detach().numpy()
    traced = image.clone()
    traced.paths[1].points = rectangle(-1.0, 12.0, 20.0, size + 1.0)  # the mask's trace: the last row in full
    traced.freeze()
    out = StructureRefit(iterations=40, lr_points=0.4).run(scene={**traced.to_arrays(), "quantised": target},
                                                           image={"image": target})
    fitted = Scene.from_arrays(out)
    drawn = render_scene(fitted).detach().numpy()
    last_row = lambda picture: float(np.abs(picture[-1, :20] - target[-1, :20]).mean())  # noqa: E731
    assert last_row(drawn) < 0.25 * last_row(render_scene(traced).detach().numpy())
    assert float(fitted.paths[1].points[:, 1].max()) < size  # the bottom edge came back inside
    assert np.abs(drawn[12:-1, 0] - target[12:-1, 0]).max() < 0.01  # the left border column stays covered
    assert torch.equal(fitted.paths[0].points, traced.paths[0].points)  # the backdrop is left as it is


def test_only_the_points_a_trace_pushed_past_the_border_are_held():
    from stages.refit import OVERSHOOT, canvas_bounds
    from vector.geometry import BORDER_PUSH

    reach = BORDER_PUSH + OVERSHOOT
    # A triangle on a 32 px canvas: a vertex inside, one just within reach below the
    # bottom border and one beyond it (a shape that goes on past the canvas).
    shape = polygon_to_points([[8.0, 8.0], [20.0, 32 + reach - 0.1], [4.0, 32 + reach + 0.5]])
    (low, high), = canvas_bounds([shape], [None], 32, 32)
    held = torch.isfinite(high[:, 1])
    assert held[0] and held[3] and not held[6]  # the anchors (points 0, 3, 6)
    assert torch.all(high[held] < 32.5) and torch.all(low[held] > -0.5)
    (low, high), = canvas_bounds([square(-1, -1, 34)], [None], 32, 32)
    assert not torch.isfinite(high).any()  # the backdrop


@pytest.mark.parametrize("radius", [0.6, 1.2])
def test_a_shape_held_at_the_border_covers_the_border_pixels_nearly_fully(radius):
    from stages.refit import BORDER_COVERAGE, border_reach
    from vector.raster import coverage, prefilter

    reach = border_reach(radius)
    with prefilter(radius):
        cov = coverage([square(-reach, -reach, 32 + 2 * reach)], 32, 32).dense(0)
    assert 0 < reach < radius
    assert abs(float(cov[16, 0]) - BORDER_COVERAGE) < 1e-3 and abs(float(cov[0, 16]) - BORDER_COVERAGE) < 1e-3

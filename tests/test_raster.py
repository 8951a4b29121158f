"""The differentiable rasterizer: areas, gradients, compositing, fill rules, bad input."""
from __future__ import annotations

import math

import pytest
import torch

from shapes import disc, square, star
from vector import raster
from vector.raster import composite, coverage, depth_levels, render, render_layers, render_scene, scene_coverage
from vector.geometry import polygon_to_points
from vector.scene import Scene

BLACK = torch.tensor([[0.0, 0.0, 0.0, 1.0]])


def covered_area(points, size):
    image = render([points], BLACK, size, size)
    return float((1.0 - image[..., 0]).sum())


@pytest.mark.parametrize("size", [32, 256])
def test_square_area_is_analytic(size):
    side = 0.45 * size
    area = covered_area(square(0.2 * size + 0.3, 0.25 * size - 0.1, side), size)
    assert area == pytest.approx(side * side, rel=0.01)


@pytest.mark.parametrize("size", [32, 256])
def test_disc_area_is_analytic(size):
    r = 0.3 * size
    area = covered_area(disc(0.5 * size + 0.37, 0.5 * size - 0.21, r), size)
    assert area == pytest.approx(math.pi * r * r, rel=0.01)


def test_long_segments_are_drawn_as_curves_not_chords():
    # A disc of four cubic segments 160 px long: eight chords each would cut 0.6 % of its
    # area off (a viewer draws the curve); chords of at most MAX_CHORD px cut 0.01 %.
    r = 102.4
    area = covered_area(disc(128.37, 127.79, r, segments=4), 256)
    assert area == pytest.approx(math.pi * r * r, rel=0.001)


def test_prefilter_sets_the_band_width_inside_its_block_only():
    # A square's left edge at x = 10: pixel centres 0.5 and 1.5 px inside it, 0.5 px outside,
    # in a middle row; coverage is smoothstep((d + r) / 2r) for a signed distance d.
    def profile():
        image = render([square(10.0, 4.0, 20.0)], BLACK, 32, 28)
        return [1.0 - float(image[14, x, 0]) for x in (10, 11, 9)]

    def expected(radius):
        def smooth(d):
            s = min(max((d + radius) / (2 * radius), 0.0), 1.0)
            return s * s * (3 - 2 * s)
        return [smooth(0.5), smooth(1.5), smooth(-0.5)]

    assert raster.filter_radius() == raster.FILTER_RADIUS
    assert profile() == pytest.approx(expected(raster.FILTER_RADIUS), abs=1e-5)
    with raster.prefilter(2.0):
        assert raster.filter_radius() == 2.0
        wide = profile()
    assert wide == pytest.approx(expected(2.0), abs=1e-5) and wide[1] < 0.99
    assert raster.filter_radius() == raster.FILTER_RADIUS
    with pytest.raises(ValueError):
        with raster.prefilter(0.0):
            pass


@pytest.fixture(params=["paths", "levels"])
def walk(request, monkeypatch):
    """Composite path by path, or by depth levels (the two walks must agree)."""
    monkeypatch.setattr(raster, "LEVEL_AREA", 0 if request.param == "paths" else 10 ** 9)
    return request.param


@pytest.mark.parametrize("radius", [raster.FILTER_RADIUS, 1.7])
def test_gradients_match_central_differences(walk, radius):
    size = 24
    points = [star(10, 11, 7, 4, seed=1, dtype=torch.float64).requires_grad_(),
              star(14, 12, 6, 5, seed=2, dtype=torch.float64).requires_grad_()]
    fills = torch.tensor([[0.9, 0.2, 0.1, 0.8], [0.1, 0.5, 0.9, 0.6]], dtype=torch.float64, requires_grad=True)
    weights = torch.rand(size, size, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))

    def loss():
        with raster.prefilter(radius):
            return (render(points, fills, size, size, background=(0.3, 0.4, 0.5)) * weights).sum()

    loss().backward()
    h = 1e-5
    for tensor in points + [fills]:
        numeric = torch.zeros_like(tensor)
        with torch.no_grad():
            flat = tensor.view(-1)
            for i in range(flat.numel()):
                flat[i] += h
                up = loss().item()
                flat[i] -= 2 * h
                down = loss().item()
                flat[i] += h
                numeric.view(-1)[i] = (up - down) / (2 * h)
        assert tensor.grad.abs().max() > 1e-3  # the gradient is not trivially zero
        assert torch.allclose(tensor.grad, numeric, rtol=1e-4, atol=1e-6)


def test_over_rule_on_two_overlapping_paths():
    size = 16
    back = square(2, 2, 8)   # pixels 2..9
    front = square(6, 6, 8)  # pixels 6..13
    fills = torch.tensor([[1.0, 0.0, 0.0, 0.6], [0.0, 0.0, 1.0, 0.5]])
    bg = torch.tensor([0.2, 0.9, 0.4])
    image = render([back, front], fills, size, size, background=bg)
    only_back = bg * 0.4 + fills[0, :3] * 0.6
    both = only_back * 0.5 + fills[1, :3] * 0.5
    only_front = bg * 0.5 + fills[1, :3] * 0.5
    assert torch.allclose(image[4, 4], only_back, atol=1e-6)
    assert torch.allclose(image[8, 8], both, atol=1e-6)
    assert torch.allclose(image[12, 12], only_front, atol=1e-6)
    assert torch.allclose(image[0, 15], bg, atol=1e-6)
    swapped = render([front, back], fills.flip(0), size, size, background=bg)
    assert not torch.allclose(swapped[8, 8], both, atol=1e-3)  # order matters


def test_transparent_canvas_gives_premultiplied_rgba():
    fills = torch.tensor([[1.0, 0.5, 0.0, 0.5]])
    image = render([square(2, 2, 8)], fills, 12, 12, background=None)
    assert image.shape == (12, 12, 4)
    assert torch.allclose(image[5, 5], torch.tensor([0.5, 0.25, 0.0, 0.5]))
    assert torch.all(image[0, 11] == 0)


def test_cover_is_the_alpha_of_the_paths_over_a_clear_canvas():
    """Two half-opaque squares overlapping: cover is 0.5 on one, 0.75 on both, 0 on none,
    the alpha channel of their render over a clear canvas."""
    fills = torch.tensor([[1.0, 0.5, 0.0, 0.5], [0.0, 0.2, 0.9, 0.5]])
    cov = coverage([square(2, 2, 8), square(6, 6, 8)], 16, 16)
    hidden = raster.cover(cov, fills)
    assert hidden[3, 3].item() == pytest.approx(0.5) and hidden[8, 8].item() == pytest.approx(0.75)
    assert hidden[0, 15].item() == 0.0
    assert torch.allclose(hidden, composite(cov, fills, None)[..., 3])


def _bowtie_with_loop():
    # A pentagram: its centre has winding number 2.
    angles = [math.pi / 2 + k * 4 * math.pi / 5 for k in range(5)]
    return polygon_to_points([[16 + 14 * math.cos(a), 16 - 14 * math.sin(a)] for a in angles])


def test_fill_rule_on_self_intersecting_path():
    path = _bowtie_with_loop()
    nonzero = render([path], BLACK, 32, 32, fill_rule="nonzero")
    evenodd = render([path], BLACK, 32, 32, fill_rule="evenodd")
    assert nonzero[16, 16, 0] == pytest.approx(0.0)  # centre: winding 2 -> filled
    assert evenodd[16, 16, 0] == pytest.approx(1.0)  # centre: even -> empty
    # A point in a star tip has winding 1 and is filled under both rules.
    assert nonzero[8, 16, 0] == pytest.approx(0.0) and evenodd[8, 16, 0] == pytest.approx(0.0)


def test_empty_scene_and_off_canvas_paths_leave_the_background():
    bg = torch.tensor([0.1, 0.2, 0.3])
    empty = render([], torch.zeros(0, 4), 10, 8, background=bg)
    assert empty.shape == (8, 10, 3) and torch.allclose(empty, bg.expand(8, 10, 3))
    far = square(100, 100, 5).requires_grad_()
    fills = torch.tensor([[1.0, 0.0, 0.0, 1.0]], requires_grad=True)
    image = render([far], fills, 10, 8, background=bg)
    assert torch.allclose(image, bg.expand(8, 10, 3))
    image.sum().backward()
    assert torch.all(far.grad == 0) and torch.all(fills.grad == 0)


def test_partly_off_canvas_path_is_clipped_correctly():
    # A square that hangs over the left and top edges: the visible part is 6 x 6.
    area = covered_area(square(-4, -4, 10), 16)
    assert area == pytest.approx(36, rel=0.02)


@pytest.mark.parametrize("bad", ["nan", "inf", "no_segment", "bad_shape"])
def test_bad_points_raise_naming_the_path(bad):
    good = square(1, 1, 5)
    broken = {"nan": good.clone().index_fill_(0, torch.tensor([2]), float("nan")),
              "inf": good.clone().index_fill_(0, torch.tensor([0]), float("inf")),
              "no_segment": torch.zeros(0, 2),
              "bad_shape": torch.zeros(4, 2)}[bad]
    with pytest.raises(ValueError, match="path 7"):
        render([good, broken], torch.ones(2, 4), 8, 8, ids=[3, 7])


def test_colours_outside_unit_range_are_clamped_and_finite():
    fills = torch.tensor([[2.0, -1.0, 0.5, 1.5]], requires_grad=True)
    image = render([square(1, 1, 6)], fills, 8, 8)
    assert torch.allclose(image[3, 3], torch.tensor([1.0, 0.0, 0.5]))
    image.sum().backward()
    assert torch.isfinite(fills.grad).all()


def test_degenerate_path_has_finite_gradients():
    point = torch.full((3, 2), 4.0, requires_grad=True)  # all controls in one spot
    image = render([point], BLACK, 8, 8)
    image.sum().backward()
    assert torch.isfinite(image).all() and torch.isfinite(point.grad).all()


def test_coverage_masks_and_layers():
    scene = Scene(20, 20)
    scene.append(square(0, 0, 20), (0.5, 0.5, 0.5, 1.0), layer=0)
    scene.append(square(3, 3, 6), (1.0, 0.0, 0.0, 1.0), layer=1)
    scene.append(square(11, 11, 6), (0.0, 0.0, 1.0, 1.0), layer=2, role="visual")
    masks = scene_coverage(scene).masks()
    assert masks.shape == (3, 20, 20)
    assert masks[1].sum() == pytest.approx(36, rel=0.05) and masks[1, 15, 15] == 0
    layers = render_layers(scene)
    assert len(layers) == 3
    assert torch.allclose(layers[0][5, 5], torch.tensor([0.5, 0.5, 0.5]))
    assert torch.allclose(layers[1][5, 5], torch.tensor([1.0, 0.0, 0.0]))
    assert torch.allclose(layers[1][13, 13], torch.tensor([0.5, 0.5, 0.5]))
    assert torch.allclose(layers[2], render_scene(scene))


def test_fitting_reduces_error():
    size = 32
    target = render([disc(16, 16, 9)], torch.tensor([[0.9, 0.3, 0.1, 1.0]]), size, size).detach()
    points = square(8, 8, 10).clone().requires_grad_()
    fill = torch.tensor([[0.5, 0.5, 0.5, 1.0]], requires_grad=True)
    optimizer = torch.optim.Adam([{"params": [points], "lr": 0.5}, {"params": [fill], "lr": 0.05}])
    losses = []
    for _ in range(60):
        optimizer.zero_grad()
        loss = ((render([points], fill, size, size) - target) ** 2).mean()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.2 * losses[0]


def test_one_channel_composite_is_the_first_channel_of_the_rgb_one():
    points = [star(10, 11, 7, 4, seed=1).requires_grad_(), star(14, 12, 6, 5, seed=2).requires_grad_()]
    fills = torch.tensor([[0.9, 0.2, 0.1, 0.8], [0.1, 0.5, 0.9, 0.6]], requires_grad=True)
    weights = torch.rand(24, 24, generator=torch.Generator().manual_seed(0))
    results = []
    for background in (torch.tensor([0.3, 0.4, 0.5]), torch.tensor([0.3])):
        cov = coverage(points, 24, 24)
        image = composite(cov, fills, background)
        assert image.shape == (24, 24, background.shape[0])
        grads = torch.autograd.grad((image[..., 0] * weights).sum(), points + [fills])
        results.append((image[..., 0].detach(), grads))
    assert torch.equal(results[0][0], results[1][0])
    for rgb, grey in zip(results[0][1], results[1][1]):
        assert torch.allclose(rgb, grey, atol=1e-6)
    assert results[1][1][2][:, 1:3].abs().max() == 0  # green and blue paint nothing


def test_depth_levels_keep_the_order_of_overlapping_boxes_only():
    # 0 and 1 apart; 2 over both; 3 apart from all; 4 over 2.
    boxes = [(0, 0, 4, 4), (10, 0, 14, 4), (2, 2, 12, 6), (20, 20, 22, 22), (5, 5, 6, 6)]
    assert depth_levels(boxes) == [0, 0, 1, 0, 2]
    assert depth_levels([]) == []


@pytest.mark.parametrize("background", [torch.tensor([0.3, 0.4, 0.5]), None])
def test_both_walks_composite_alike(monkeypatch, background):
    points = [star(8 + 5 * (k % 4), 8 + 4 * (k // 4), 3 + k % 3, 4, seed=k) for k in range(12)]
    points.append(square(40, 40, 5))  # off the canvas
    fills = torch.rand(13, 4, generator=torch.Generator().manual_seed(3))
    weights = torch.rand(24, 24, 4, generator=torch.Generator().manual_seed(4))
    results = []
    for area in (0, 10 ** 9):
        monkeypatch.setattr(raster, "LEVEL_AREA", area)
        cov = coverage(points, 24, 24)
        values = cov.values = cov.values.detach().requires_grad_()
        colours = fills.clone().requires_grad_()
        image = composite(cov, colours, background)
        grads = torch.autograd.grad((image * weights[..., :image.shape[-1]]).sum(), [values, colours])
        results.append((image.detach(), grads))
    assert torch.equal(results[0][0], results[1][0])
    for by_path, by_level in zip(results[0][1], results[1][1]):
        assert by_path.abs().max() > 0
        assert torch.allclose(by_path, by_level, atol=1e-6)

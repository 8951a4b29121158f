"""Stage II, the export and the CLI contract end to end."""
from __future__ import annotations

import io
import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch
from PIL import Image

from conftest import FAST, run_cli, run_pipeline
from pipeline.cache import Cache
from shapes import square
from stages.visual import VisualRefinement, boundary_weight, error_regions, error_segments, grow_regions
from vector.scene import Scene

SVG = "{http://www.w3.org/2000/svg}"


def refinement(**overrides):
    settings = dict(num_paths=10, iterations=3, cleanup_iterations=2, lr_points=8.0)  # 1 px a step at 64 px
    settings.update(overrides)
    stage = VisualRefinement(**settings)
    stage._bg = torch.ones(3)
    stage._scale, stage._area = 64 / 512, (64 / 512) ** 2
    stage._visual_layer = 1
    stage._kept_weight = np.zeros((64, 64), np.float32)
    stage._queried, stage._kept_selected = np.zeros((64, 64), bool), np.zeros((64, 64), bool)
    stage._segment_of = {}
    stage._rng = np.random.default_rng(stage.seed)
    return stage


def simple_scene():
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (0.9, 0.9, 0.9, 1.0), layer=0, frozen=True)
    return scene


def test_error_regions_are_ranked_by_size():
    error = np.zeros((32, 32))
    error[2:12, 2:12] = 0.5   # 100 px
    error[20:25, 20:30] = 0.5  # 50 px, same bin
    error[28:30, 0:3] = 0.9   # 6 px
    regions = error_regions(error, bins=4, count=2, min_area=1)
    assert [int(r.sum()) for r in regions] == [100, 50]
    assert error_regions(np.zeros((8, 8)), bins=4, count=3, min_area=1) == []


def test_error_regions_of_touching_bins_stay_apart_and_ties_go_to_the_lower_bin():
    error = np.zeros((16, 16))
    error[0:4, 0:4] = 0.9   # 16 px, high bin, first in scan order
    error[0:4, 4:8] = 0.1   # 16 px, low bin, touching it
    error[8:10, 0:2] = 0.1  # 4 px, low bin
    error[9, 2] = 0.9       # beside the low bin only: a region of its own
    error[14, 10:13] = 0.9  # 3 px; now half the pixels are high, so the median splits the bins
    regions = error_regions(error, bins=2, count=5, min_area=1)
    assert [int(r.sum()) for r in regions] == [16, 16, 4, 3, 1]
    assert regions[0][0, 4] and regions[1][0, 0]  # the tie: the low bin first
    assert not (regions[0] & regions[1]).any()


def test_grown_regions_share_out_the_error_part_they_lie_in_and_no_other():
    error = np.zeros((16, 40))
    error[4, 0:40] = np.tile([0.2, 0.5, 0.8, 0.35], 10)  # a line whose error changes pixel by pixel
    error[12:14, 0:4] = 0.5                               # an error part apart from it
    seeds = [np.zeros((16, 40), bool) for _ in range(2)]
    seeds[0][4, 5], seeds[1][4, 30] = True, True          # two 1 px regions on the line
    grown = grow_regions(seeds, error > 0)
    assert [int(r.sum()) for r in grown] == [18, 22]      # the line, cut halfway between them
    assert grown[0][4, 0:18].all() and grown[1][4, 18:40].all()
    assert not (grown[0] | grown[1])[12:14].any()         # the part without a region stays unclaimed
    owners = np.where(error > 0, 1, 0)
    owners[4, 10:40] = 2                                  # the line shows two objects: each keeps its own
    split = grow_regions(seeds, owners)
    assert [int(r.sum()) for r in split] == [10, 30]


@pytest.mark.parametrize("grow, covered", [(0.0, (0.0, 0.5)), (512.0, (0.9, 1.0))])
def test_a_new_path_grown_over_a_thin_line_starts_on_all_of_it(grow, covered):
    from vector.raster import scene_masks

    image = np.full((64, 64, 3), 0.9, np.float32)
    line = np.zeros((64, 64), bool)
    line[30:32, 8:56] = True
    # An anti-aliased stroke: its shade changes along it, so its error falls in many bins.
    image[line] = (np.tile([0.1, 0.3, 0.5, 0.2], 24)[:, None] * np.ones(3))
    stage = refinement(grow_distance=grow)
    stage._plain, stage._flat = None, True
    scene = simple_scene()
    stage.add_paths(scene, 1, image, image)
    drawn = scene_masks(scene)[1]
    share = (drawn & line).sum() / line.sum()
    assert covered[0] <= share <= covered[1]


def test_live_circles_start_inside_a_non_convex_region():
    region = np.zeros((64, 64), bool)
    region[4:60, 4:12] = True    # an L: its centroid lies outside it
    region[52:60, 4:60] = True
    rows, cols = np.nonzero(region)
    fixed = refinement(init_shape="circle", init_radius=16.0).new_path(region).numpy()
    centre = fixed.mean(0)
    assert region[int(centre[1]), int(centre[0])]
    assert np.allclose(np.linalg.norm(fixed[::3] - centre, axis=1), 16.0 * 64 / 512, atol=1e-3)
    equal_area = refinement(init_shape="circle").new_path(region).numpy()
    assert np.allclose(equal_area.mean(0), (cols.mean() + 0.5, rows.mean() + 0.5), atol=1e-3)
    assert np.allclose(np.linalg.norm(equal_area[::3] - equal_area.mean(0), axis=1), np.sqrt(region.sum() / np.pi), atol=1e-3)
    with pytest.raises(Exception, match="init_radius"):
        VisualRefinement(num_paths=4, init_shape="circle", init_radius=0)


def test_live_fills_its_block_at_random_points_once_no_error_region_is_left():
    from vector.raster import render_scene

    scene = simple_scene()
    picture = render_scene(scene).detach().numpy().copy()
    picture[20:30, 20:30] = (0.1, 0.2, 0.3)  # the one error region
    picture[:, 40:] += 0.1  # an error under LIVE's threshold: no region

    def added(**settings):
        stage, copy = refinement(init_shape="circle", init_radius=8.0, error_threshold=0.1, **settings), scene.clone()
        count = stage.add_paths(copy, 6, picture, picture)
        return count, copy.paths[1:]

    count, paths = added()
    assert count == 1 and len(paths) == 1  # the paper's rule: one region, one path
    count, paths = added(random_positions=True, seed=3)
    assert count == 6 and len(paths) == 6
    centres = [p.points.detach().numpy().mean(0) for p in paths[1:]]
    assert all(0 <= x < 64 and 0 <= y < 64 for x, y in centres)
    for path, (x, y) in zip(paths[1:], centres):  # each takes the input's colour at its start
        assert np.allclose(path.fill.detach().numpy(), (*picture[int(y), int(x)], 1.0), atol=1e-6)
    again = added(random_positions=True, seed=3)[1]
    other = added(random_positions=True, seed=4)[1]
    assert all(torch.equal(p.points, q.points) for p, q in zip(paths, again))
    assert not torch.equal(paths[1].points, other[1].points)


def test_udf_weight_is_one_on_the_boundary_and_zero_beyond_the_distance():
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    weight = boundary_weight(mask, 5.0)
    assert weight[10, 20] == pytest.approx(0.9) and weight[9, 20] == pytest.approx(0.9)  # either side
    assert weight[12, 20] == pytest.approx(0.5) and weight[7, 20] == pytest.approx(0.5)
    assert weight[20, 20] == 0 and weight[0, 0] == 0  # farther than 5 px, inside and out
    assert not boundary_weight(np.zeros((8, 8), bool), 5.0).any() and not boundary_weight(np.ones((8, 8), bool), 5.0).any()


def test_udf_loss_ignores_errors_far_from_the_new_paths():
    from vector.raster import render_scene

    scene = simple_scene()
    scene.append(square(10, 10, 12), (0.2, 0.4, 0.8, 1.0), layer=1, role="visual")
    target = render_scene(scene).detach().clone()
    target[48:60, 48:60] = 0.0  # an error 26 px from the new path
    start = scene.paths[1].points.clone()
    new = frozenset({scene.paths[1].id})
    weighted = refinement(udf_distance=40.0)  # 5 px at 64
    assert weighted.optimise(scene, target, 3, "udf", new) == [0.0, 0.0, 0.0]
    assert torch.equal(scene.paths[1].points, start)
    assert refinement().optimise(scene, target, 1, "mse", new)[0] > 0.01
    with pytest.raises(Exception, match="udf_distance"):
        VisualRefinement(num_paths=4, udf_distance=0)


def test_sglive_segments_are_areas_of_error_ranked_by_their_summed_error():
    render = np.ones((64, 64, 3))
    target = render.copy()
    target[4:36, 4:36] = 0.6     # 1024 px of error 0.48 each: the larger area
    target[44:60, 40:56] = 0.0   # 256 px of error 3 each: the larger summed error
    target[0:4, 48:64] = 0.9     # error 0.03, under every threshold: needs no path
    segments, threshold = error_segments(render, target, 5, 0.1)
    assert threshold == pytest.approx(0.1)
    assert len(segments) == 2 and not (segments[0] & segments[1]).any()
    small, large = np.zeros((64, 64), bool), np.zeros((64, 64), bool)
    small[44:60, 40:56], large[4:36, 4:36] = True, True
    for segment, square_mask in zip(segments, (small, large)):  # the summed error ranks them
        grown = np.zeros_like(square_mask)
        rows, cols = np.nonzero(square_mask)
        grown[max(rows.min() - 2, 0):rows.max() + 3, max(cols.min() - 2, 0):cols.max() + 3] = True
        assert (segment & square_mask).sum() >= 0.8 * square_mask.sum() and not (segment & ~grown).any()
    assert not any(s[0:4, 48:64].any() for s in segments)
    assert error_segments(render, render, 5, 0.1)[0] == []
    assert len(error_segments(render, target, 1, 0.1)[0]) == 1


def test_sglive_falls_back_to_points_where_the_render_is_brighter():
    render = np.ones((64, 64, 3))
    target = render.copy()
    target[16:32, 16:32] = 0.0  # 256 px where the render is brighter; elsewhere a chance of 0.01 a pixel
    stage = refinement(init_regions="segments", random_positions=True, seed=2)
    points = stage.points_where_brighter(render, target, 0.1, 40)
    inside = sum(16 <= x < 32 and 16 <= y < 32 for x, y in points)
    assert len(points) == 40 and inside >= 28  # 87 % expected inside
    stage._rng = np.random.default_rng(2)
    assert stage.points_where_brighter(render, target, 0.1, 40) == points


def test_sglive_places_its_block_on_the_top_segment_and_weights_the_error_on_it():
    from vector.raster import render_scene

    scene = simple_scene()
    picture = render_scene(scene).detach().numpy().copy()
    picture[8:28, 8:28] = (0.1, 0.2, 0.3)
    stage = refinement(init_shape="circle", init_radius=16.0, error_threshold=0.1, init_regions="segments",
                       segment_weight=0.6)
    assert stage.add_paths(scene, 1, picture, picture) == 1
    centre = scene.paths[1].points.detach().numpy().mean(0)
    assert 8 <= centre[0] < 28 and 8 <= centre[1] < 28
    assert stage._queried[10:26, 10:26].all() and not stage._queried[40:, 40:].any()
    target = torch.as_tensor(picture)
    target[48:60, 48:60] = 0.0  # an error far from the new path, on no segment of this block
    new = frozenset({scene.paths[1].id})
    inner = scene.clone()
    inner.paths[1].fill = torch.tensor([0.1, 0.2, 0.3, 1.0])
    # Without the UDF only the path's inside on its segment counts, at 0.6: the far error does not.
    assert stage.optimise(inner, target, 1, "sg", new)[0] == pytest.approx(0.0, abs=1e-9)
    wrong = scene.clone()
    wrong.paths[1].fill = torch.tensor([0.5, 0.5, 0.5, 1.0])
    error = float(((torch.tensor([0.5, 0.5, 0.5]) - torch.tensor([0.1, 0.2, 0.3])) ** 2).mean())
    loss = stage.optimise(wrong, target, 1, "sg", new)[0]
    radius = 16.0 * 64 / 512  # 2 px: the circle covers about 4 pi px, most of them wholly
    assert 0.6 * error * 4 / 4096 < loss < 0.6 * error * math.pi * (radius + 1) ** 2 / 4096
    assert stage._kept_selected[int(centre[1]), int(centre[0])] and not stage._kept_selected[40:, 40:].any()


def test_sglive_runs_and_keeps_its_n_paths(tmp_path):
    picture = np.full((32, 32, 3), 255, np.uint8)
    picture[8:20, 10:24] = (200, 30, 40)
    Image.fromarray(picture).save(tmp_path / "flat.png")
    metrics = run_pipeline(tmp_path / "run", tmp_path / "cache", f"input={tmp_path / 'flat.png'}", *FAST,
                           "method=sglive", "num_paths=24", "baselines.iterations=12")
    assert metrics["num_paths"] == 24 and "paths_note" not in metrics


def test_containment_keeps_a_visual_path_inside_its_segment():
    from vector.raster import render_scene, scene_coverage

    def grown(contain_weight):
        scene = simple_scene()
        scene.append(square(8, 20, 12), (0.2, 0.4, 0.8, 1.0), layer=1, role="visual")
        wanted = simple_scene()
        wanted.append(square(8, 20, 40), (0.2, 0.4, 0.8, 1.0), layer=1, role="visual")  # wider, across x = 32
        stage = refinement(contain_weight=contain_weight)
        left = np.zeros((64, 64), bool)
        left[:, :32] = True
        parent = np.ones((64, 64), bool)  # holds the left segment: the smaller one is the path's
        stage._segments = np.stack([parent, left, ~left])
        stage.optimise(scene, render_scene(wanted).detach(), 40, "contain")
        assert stage._segment_of == ({scene.paths[1].id: 1} if contain_weight else {})
        cov = scene_coverage(scene).masks()[1].numpy()
        return cov[:, 32:].sum() / cov.sum()

    free, kept = grown(0.0), grown(1.0)
    assert free > 0.2 and kept < 0.5 * free
    with pytest.raises(Exception, match="contain_weight"):
        VisualRefinement(num_paths=4, contain_weight=-1)


def test_on_a_transparent_input_a_white_path_spilling_onto_clear_pixels_is_pulled_back():
    """A white square on a clear canvas, composited over white: the picture is all white.
    The structure draws the square; a white detail path twice its size matches the picture
    as well. With ``clear_weight`` what the paths hide of the clear pixels counts, and the
    detail path leaves them; without it nothing moves it. The white backdrop, which the SVG
    leaves out, hides nothing."""
    from vector.raster import scene_coverage

    clear = np.ones((64, 64), bool)
    clear[16:40, 16:40] = False

    def spill(clear_weight):
        scene = Scene(64, 64)
        scene.append(square(-1, -1, 66), (1.0, 1.0, 1.0, 1.0), layer=0, frozen=True)
        scene.append(square(16, 16, 24), (1.0, 1.0, 1.0, 1.0), layer=1, frozen=True)
        scene.append(square(8, 8, 40), (1.0, 1.0, 1.0, 1.0), layer=2, role="visual")
        stage = refinement(clear_weight=clear_weight)
        stage._clear = torch.as_tensor(clear, dtype=torch.float32) if clear_weight else None
        stage.optimise(scene, torch.ones(64, 64, 3), 40, "clear")
        return float(scene_coverage(scene).masks()[2].numpy()[clear].sum())

    before = 40 * 40 - 24 * 24
    assert spill(0.0) == pytest.approx(before, rel=0.01) and spill(1.0) < 0.05 * before
    with pytest.raises(Exception, match="clear_weight"):
        VisualRefinement(num_paths=4, clear_weight=-1)


def test_xing_loss_is_zero_for_circles_and_positive_for_a_looping_segment():
    from vector.geometry import circle_points, crossing_penalty

    circle = circle_points(20, 20, 8)
    assert crossing_penalty(circle).item() == 0 and crossing_penalty(circle.flip(0)).item() == 0
    # One segment (A, B, C, D=A) whose end handle CD comes back across its start handle AB.
    loop = torch.tensor([[0.0, 0.0], [4.0, 4.0], [8.0, 4.0]], requires_grad=True)
    penalty = crossing_penalty(loop)
    assert penalty.item() > 0.1
    penalty.backward()
    with torch.no_grad():
        assert crossing_penalty(loop - 0.5 * loop.grad).item() < penalty.item()
    # Two contours: each segment closes on the start of its own contour.
    both = torch.cat([circle, circle_points(50, 50, 4)])
    assert crossing_penalty(both, [4, 4]).item() == 0


def test_removal_drops_a_path_hidden_behind_an_opaque_one():
    scene = simple_scene()
    scene.append(square(20, 20, 8), (1.0, 0.0, 0.0, 1.0), layer=1, role="visual")   # hidden
    scene.append(square(10, 10, 30), (0.0, 0.0, 1.0, 1.0), layer=1, role="visual")  # in front
    scene.append(square(50, 50, 8), (0.0, 1.0, 0.0, 1.0), layer=1, role="visual")   # visible
    hidden_id = scene.paths[1].id
    assert refinement().remove_invisible(scene) == 1
    assert hidden_id not in [p.id for p in scene.paths] and len(scene) == 3


def test_the_final_clean_up_leaves_no_path_it_would_remove():
    from vector.raster import render_scene

    picture = render_scene(simple_scene()).detach().numpy().copy()
    picture[10:20, 10:20] = (0.1, 0.2, 0.7)
    picture[40:50, 30:44] = (0.7, 0.2, 0.1)

    # The slivers here change the render by about 8 to 700 (sum |diff| at 512): at the default
    # threshold of 7, whether any of them goes would be left to rounding.
    threshold = 40.0

    def result(final):  # a picture done with two paths, asked for 30: the last round adds slivers
        stage = VisualRefinement(num_paths=30, rounds=2, iterations=20, cleanup_iterations=5, final_cleanup=final,
                                 lr_points=8.0, remove_threshold=threshold)
        out = stage.run(scene=simple_scene().to_arrays(), image={"image": picture.astype(np.float32)})
        return Scene.from_arrays(out), out["rounds"][-1]

    kept, last = result("none")
    cleaned, final = result("all")
    assert last["removed"] == 0 and final["removed"] > 0 and len(cleaned) == len(kept) - final["removed"]
    judge = refinement(remove_threshold=threshold)
    assert judge.remove_invisible(cleaned) == 0 < judge.remove_invisible(kept)
    error = [float(((render_scene(s).detach().numpy() - picture) ** 2).mean()) for s in (kept, cleaned)]
    assert error[1] <= error[0] + 1e-4


def test_the_bounded_final_removal_keeps_the_added_error_within_its_share():
    from vector.raster import render_scene

    target = torch.full((64, 64, 3), 0.9)
    target[8:56, 8:56] = 0.1  # a dark square, mostly left undrawn: the error the scene starts with

    def scene_with_patches():
        scene = simple_scene()
        for x, side in ((32, 5), (12, 2), (22, 3)):  # dark patches on it: each one's removal adds error
            scene.append(square(x, 30, side), (0.1, 0.1, 0.1, 1.0), layer=1, role="visual")
        scene.append(square(2, 2, 3), (1.0, 0.0, 0.0, 1.0), layer=1, role="visual")  # red on grey: its removal helps
        return scene

    def error(scene):
        return float(((render_scene(scene).detach() - target) ** 2).double().sum())

    stage = refinement(remove_threshold=1e6)  # every path passes the render-change test alone
    before = error(scene_with_patches())
    costs = []
    for k in (1, 2, 3):
        without = scene_with_patches()
        without.paths.pop(k)
        costs.append(error(without) - before)
    large, small, middle = costs
    assert 0 < small < middle < large and small + middle < large

    unbounded = scene_with_patches()
    assert stage.remove_invisible(unbounded) == 4
    strict = scene_with_patches()
    assert stage.remove_invisible(strict, target=target, tolerance=0.0) == 1
    assert [p.fill[0].item() for p in strict.paths[1:]] == pytest.approx([0.1, 0.1, 0.1])
    # Room for the large patch and half the small one; judged cheapest first, the small and
    # the middle one go and the large one stays (in document order the large one would go).
    tolerance = (large + 0.5 * small) / before
    bounded = scene_with_patches()
    ids = [p.id for p in bounded.paths]
    assert stage.remove_invisible(bounded, target=target, tolerance=tolerance) == 3
    assert [p.id for p in bounded.paths] == [ids[0], ids[1]]
    assert error(bounded) <= (1 + tolerance) * before
    with pytest.raises(Exception, match="final_cleanup_tolerance"):
        VisualRefinement(num_paths=4, final_cleanup_tolerance=-0.1)


def test_the_plain_clean_up_judges_only_the_paths_on_the_plain_background():
    scene = simple_scene()
    scene.append(square(20, 20, 20), (0.8, 0.1, 0.1, 1.0), layer=1, frozen=True)     # an object
    scene.append(square(46, 25, 3), (0.9, 0.9, 0.9, 1.0), layer=2, role="visual")  # grey, on the background
    scene.append(square(25, 25, 3), (0.8, 0.1, 0.1, 1.0), layer=2, role="visual")  # red, on the object
    stage = refinement()
    stage._plain = np.ones((64, 64), bool)
    stage._plain[20:40, 20:40] = False
    assert stage.mostly_on_plain_background(scene) == {0, 2}
    sliver, inner = scene.paths[2].id, scene.paths[3].id
    assert stage.remove_invisible(scene, stage.mostly_on_plain_background(scene)) == 1
    assert sliver not in [p.id for p in scene.paths] and inner in [p.id for p in scene.paths]
    with pytest.raises(Exception, match="final_cleanup"):
        VisualRefinement(num_paths=4, final_cleanup="yes")


def test_patches_of_the_background_colour_on_it_are_background_patches():
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (1.0, 1.0, 1.0, 1.0), layer=0, frozen=True)         # background
    scene.append(square(20, 20, 20), (0.8, 0.1, 0.1, 1.0), layer=1, frozen=True)         # an object
    scene.append(square(38, 24, 6), (0.97, 0.97, 0.97, 1.0), layer=2, role="visual")     # white, mostly on the background
    scene.append(square(25, 25, 6), (1.0, 1.0, 1.0, 1.0), layer=2, role="visual")        # white, on the object: its own part
    scene.append(square(46, 46, 6), (0.2, 0.3, 0.9, 1.0), layer=2, role="visual")        # blue, on the background
    stage = refinement(plain_background=0.1)
    stage._plain = np.ones((64, 64), bool)
    stage._plain[20:40, 20:40] = False
    stage._plain_colour = np.ones(3)
    assert stage.background_patches(scene) == {2}
    stage._plain = None
    assert stage.background_patches(scene) == set()


@pytest.mark.parametrize("final, threshold, kept", [("plain", None, 0), ("plain", 21.0, 1), ("none", None, 2)])
def test_the_plain_clean_up_drops_the_patches_of_the_background(final, threshold, kept):
    picture = np.ones((64, 64, 3), np.float32)
    picture[20:40, 20:40] = (0.8, 0.1, 0.1)
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (1.0, 1.0, 1.0, 1.0), layer=0, frozen=True)
    scene.append(square(20, 20, 22), (0.8, 0.1, 0.1, 1.0), layer=1, frozen=True)   # 2 px past the object
    scene.append(square(40, 22, 3), (1.0, 1.0, 1.0, 1.0), layer=2, role="visual")  # hides part of that overshoot
    scene.append(square(50, 50, 3), (1.0, 1.0, 1.0, 1.0), layer=2, role="visual")  # hides nothing
    stage = VisualRefinement(num_paths=4, rounds=1, iterations=0, cleanup_iterations=0, plain_background=0.1,
                             final_cleanup=final, patch_threshold=threshold)
    out = Scene.from_arrays(stage.run(scene=scene.to_arrays(), image={"image": picture}))
    # With a threshold, the patch over nine pixels of red stays: without it they would show.
    assert [p.role for p in out.paths].count("visual") == kept
    if kept == 1:
        assert out.paths[-1].points.min() < 45


def test_merging_joins_overlapping_paths_of_one_colour():
    scene = simple_scene()
    scene.append(square(10, 10, 20), (0.2, 0.5, 0.8, 1.0), layer=1, role="visual")
    scene.append(square(20, 20, 20), (0.22, 0.5, 0.8, 1.0), layer=1, role="visual")
    scene.append(square(45, 5, 10), (0.2, 0.5, 0.8, 1.0), layer=1, role="visual")  # apart: kept
    # Side by side: their boxes (with the 1 px band) meet, their pixels do not: kept.
    scene.append(square(30, 45, 10), (0.2, 0.5, 0.8, 1.0), layer=1, role="visual")
    scene.append(square(41, 45, 10), (0.2, 0.5, 0.8, 1.0), layer=1, role="visual")
    assert refinement().merge_similar(scene) == 1
    assert len(scene) == 5
    merged = scene.paths[-1]
    assert merged.fill[0].item() == pytest.approx(0.21, abs=1e-6)
    from vector.raster import coverage
    drawn = coverage([merged.points], 64, 64).masks()[0] >= 0.5
    assert drawn[12, 12] and drawn[38, 38] and not drawn[5, 50]


def test_stage_two_never_moves_structure_paths(tmp_path, image_file):
    cache = tmp_path / "cache"
    run_pipeline(tmp_path / "run", cache, f"input={image_file}", *FAST, "canvas.size=48", "num_paths=12")
    lineage = json.loads((tmp_path / "run" / "lineage.json").read_text())
    store = Cache(cache)
    before = Scene.from_arrays(store.load(lineage["refit"]["key"]))
    after = Scene.from_arrays(store.load(lineage["visual"]["key"]))
    frozen = [p for p in after.paths if p.frozen]
    assert len(frozen) == len(before) > 0
    for old, new in zip(before.paths, frozen):
        assert torch.equal(old.points, new.points) and torch.equal(old.fill, new.fill) and old.id == new.id
    assert len(after) > len(before)


def test_end_to_end_run_folder_follows_the_contract(tmp_path, image_file):
    out = tmp_path / "run"
    result = run_cli(f"input={image_file}", *FAST, "canvas.size=64", "num_paths=16", "seed=3",
                     f"hydra.run.dir={out}", cache=tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == str(out / "final.svg")
    root = ET.fromstring((out / "final.svg").read_text())
    groups = [g for g in root.findall(f"{SVG}g") if g.get("id") != "background"]
    assert groups and all(g.get("{http://www.inkscape.org/namespaces/inkscape}groupmode") == "layer" for g in groups)
    paths = [p for g in groups for p in g.findall(f"{SVG}path")]
    assert root.findall(f"{SVG}path") == []  # every path sits in a layer group
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(paths) == metrics["num_paths"] <= 16
    assert {"mse", "psnr", "ssim", "num_paths", "num_layers", "seconds"} <= set(metrics)
    assert 0 <= metrics["mse"] < 0.1 and metrics["psnr"] > 10 and -1 <= metrics["ssim"] <= 1
    assert metrics["psnr"] == pytest.approx(10 * math.log10(1 / metrics["mse"]), abs=0.01)
    assert metrics["num_layers"] == len({g.get("data-layer") for g in groups})
    stages = ["load", "simplify", "segment", "layer_masks", "init_paths", "structure", "color", "refit", "visual",
              "polish", "export", "reference_segment", "evaluate"]
    assert set(stages) | {"total", "this_run"} <= set(metrics["seconds"])
    lineage = json.loads((out / "lineage.json").read_text())
    assert list(lineage) == stages
    for record in lineage.values():
        assert len(record["key"]) == 64 and record["status"] == "computed" and record["seconds"] >= 0
    assert Image.open(out / "final.png").size == (64, 64)
    assert sorted(p.name for p in (out / "levels").iterdir()) == [f"level_{i}.png" for i in range(5)]
    upto = sorted((out / "layers").glob("upto_*.png"))
    assert len(upto) == metrics["num_layers"]


def test_independent_render_of_the_svg_matches_final_png(tmp_path, image_file):
    resvg_py = pytest.importorskip("resvg_py")
    out = tmp_path / "run"
    metrics = run_pipeline(out, tmp_path / "cache", f"input={image_file}", *FAST, "canvas.size=128", "num_paths=24")
    ours = np.asarray(Image.open(out / "final.png").convert("RGB"), dtype=np.float64) / 255
    png = resvg_py.svg_to_bytes(svg_string=(out / "final.svg").read_text(), width=128, height=128)
    theirs = np.asarray(Image.open(io.BytesIO(bytes(png))).convert("RGB"), dtype=np.float64) / 255
    assert 10 * math.log10(1 / np.mean((ours - theirs) ** 2)) >= 40.0  # 38 dB with a 1 px prefilter
    # svg_mse is the written SVG as that viewer draws it, against the input canvas.
    target = np.asarray(Image.open(out / "input.png").convert("RGB"), dtype=np.float64) / 255
    # Not also asked to differ from ``mse``: at 40 dB apart the two renders can agree to the
    # 6 decimals the figures are stored with.
    assert metrics["svg_mse"] == pytest.approx(np.mean((theirs - target) ** 2), abs=1e-5)


def test_path_count_sweep_reuses_upstream_stages(tmp_path, image_file):
    sweep = tmp_path / "sweep"
    result = run_cli("-m", f"input={image_file}", *FAST, "num_paths=8,12", f"hydra.sweep.dir={sweep}",
                     cache=tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    second = json.loads((sweep / "1" / "lineage.json").read_text())
    assert all(second[name]["status"] == "hit" for name in ("load", "simplify", "segment", "layer_masks"))
    assert all(second[name]["status"] == "computed" for name in ("init_paths", "visual", "export"))
    for job, count in (("0", 8), ("1", 12)):
        assert json.loads((sweep / job / "metrics.json").read_text())["num_paths"] <= count


def test_flat_image_finishes_with_fewer_paths_and_says_so(tmp_path):
    path = tmp_path / "flat.png"
    Image.new("RGB", (40, 40), (30, 140, 200)).save(path)
    metrics = run_pipeline(tmp_path / "run", tmp_path / "cache", f"input={path}", *FAST, "num_paths=20")
    assert metrics["num_paths"] < 20 and "needed" in metrics["paths_note"]
    assert metrics["mse"] < 1e-3


@pytest.mark.parametrize("value", ["0", "-3", "2.5", "5000", "abc"])
def test_bad_path_counts_exit_2(value, tmp_path, image_file):
    result = run_cli(f"input={image_file}", *FAST, f"num_paths={value}", f"hydra.run.dir={tmp_path / 'r'}",
                     cache=tmp_path / "cache")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "num_paths" in result.stderr


def test_error_regions_stop_at_object_borders():
    error = np.zeros((32, 32))
    error[4:20, 4:28] = 0.5           # one error patch across two objects
    owner = np.zeros((32, 32), np.int64)
    owner[:, 16:] = 3
    assert len(error_regions(error, bins=1, count=4, min_area=1)) == 1
    split = error_regions(error, bins=1, count=4, min_area=1, owner=owner)
    assert sorted(int(r.sum()) for r in split) == [192, 192]
    assert all(len(np.unique(owner[r])) == 1 for r in split)


def test_a_detail_path_stays_inside_its_structure_object():
    from vector.raster import render_scene, scene_coverage, scene_masks

    def grown(contain_weight):
        scene = simple_scene()
        scene.append(square(4, 4, 28), (0.8, 0.3, 0.2, 1.0), layer=1, frozen=True)   # the object, x < 32
        scene.append(square(8, 12, 12), (0.2, 0.4, 0.8, 1.0), layer=2, role="visual")  # its detail
        wanted = scene.clone()
        wanted.paths[2].points = square(8, 12, 40)                                    # pulled across x = 32
        stage = refinement(contain_weight=contain_weight, contain_in="structure")
        stage._segments = scene_masks(scene.select(lambda p: p.frozen))
        stage.optimise(scene, render_scene(wanted).detach(), 40, "contain")
        cov = scene_coverage(scene).masks()[2].numpy() >= 0.5
        return (cov & ~stage._segments[1]).sum() / cov.sum(), stage._segment_of

    free, _ = grown(0.0)
    kept, owners = grown(1.0)
    assert free > 0.25 and kept < 0.05 and list(owners.values()) == [1]
    with pytest.raises(Exception, match="contain_in"):
        VisualRefinement(num_paths=4, contain_in="elsewhere")


def test_no_path_is_added_to_patch_the_plain_background():
    from vector.raster import render_scene

    truth = simple_scene()
    truth.paths[0].fill = torch.tensor([1.0, 1.0, 1.0, 1.0])
    truth.append(square(20, 20, 24), (0.8, 0.2, 0.2, 1.0), layer=1)
    image = render_scene(truth).detach().numpy()
    drawn = truth.clone()
    drawn.paths[1].points = square(14, 14, 36)   # a shape spilling over the white background
    drawn.freeze()
    from stages.images import plain_background
    from vector.raster import scene_masks

    white = plain_background(image, 0.1)
    patched = {}
    for plain in (None, 0.1):
        stage = refinement(plain_background=plain)
        stage._plain = white if plain is not None else None
        scene = drawn.clone()
        stage.add_paths(scene, 6, image, image)
        patched[plain] = int((scene_masks(scene)[2:].any(0) & white).sum())  # new paths on the background
    assert patched[None] > 100 and patched[0.1] < 0.2 * patched[None]


def test_the_step_of_the_points_is_a_length_scaled_with_the_canvas():
    from vector.raster import render_scene

    def largest_move(scale, flat=False, **settings):
        scene = simple_scene()
        scene.append(square(20, 20, 12), (0.2, 0.3, 0.8, 1.0), layer=1)
        target = render_scene(scene).detach().clone()
        scene.paths[1].points += 1.5  # off its place: every point has a gradient
        start = scene.paths[1].points.clone()
        stage = refinement(eps=1e-12, **settings)  # eps far below the gradients: the step is the rate
        stage._scale, stage._flat = scale, flat
        stage.optimise(scene, target, 1, "one step")
        return float((scene.paths[1].points - start).abs().max())

    # Adam's first step moves a point by its learning rate: 8 px at 512 is 1 px at 64, 2 at 128.
    assert largest_move(64 / 512) == pytest.approx(1.0, abs=1e-3)
    assert largest_move(128 / 512) == pytest.approx(2.0, abs=1e-3)
    assert largest_move(64 / 512, flat=True, lr_points_flat=4.0) == pytest.approx(0.5, abs=1e-3)
    assert largest_move(64 / 512, flat=False, lr_points_flat=4.0) == pytest.approx(1.0, abs=1e-3)


def test_flat_artwork_takes_the_flat_step():
    from vector.raster import render_scene

    picture = render_scene(simple_scene()).detach().numpy().copy()
    picture[10:22, 10:22] = (0.1, 0.2, 0.7)  # flat colour: stages.segment.is_flat

    def result(**settings):
        stage = VisualRefinement(num_paths=3, rounds=1, iterations=4, **settings)
        out = stage.run(scene=simple_scene().to_arrays(), image={"image": picture.astype(np.float32)})
        return out["scene_points"]

    flat_step = result(lr_points=8.0, lr_points_flat=4.0)
    assert np.array_equal(flat_step, result(lr_points=0.5, lr_points_flat=4.0))
    assert not np.array_equal(flat_step, result(lr_points=8.0, lr_points_flat=8.0))


def test_flat_artwork_places_no_path_on_an_error_region_under_its_smallest_area():
    from vector.raster import scene_masks

    image = np.full((64, 64, 3), 0.9, np.float32)
    image[10:12, 10:12] = (0.1, 0.2, 0.7)   # 4 px, a pixel or two of error as an edge leaves
    image[40:47, 40:47] = (0.7, 0.1, 0.1)   # 49 px

    def placed(flat, **settings):
        stage = refinement(**settings)
        stage._plain, stage._flat = None, flat
        scene = simple_scene()
        stage.add_paths(scene, 4, image, image)
        return [tuple(np.argwhere(m).mean(0).round().astype(int)) for m in scene_masks(scene)[1:]]

    # 128 px at 512, scaled with the side: 16 px at 64.
    assert len(placed(True, min_region_area=1.0)) == 2
    assert placed(True, min_region_area=1.0, min_region_area_flat=128.0) == [(43, 43)]
    assert len(placed(False, min_region_area=1.0, min_region_area_flat=128.0)) == 2  # a photo's texture


@pytest.mark.parametrize("keep_best", [False, True])
def test_a_round_keeps_the_best_scene_its_steps_passed_through(keep_best):
    # A path already on its square, moved by steps of 25 px: every step makes it worse.
    target = torch.ones(64, 64, 3)
    target[16:48, 16:48] = 0.2
    scene = simple_scene()
    scene.paths[0].fill = torch.tensor([1.0, 1.0, 1.0, 1.0])
    scene.append(square(16, 16, 32), (0.2, 0.2, 0.2, 1.0), layer=1)
    stage = refinement(lr_points=200.0)
    start = scene.paths[1].points.clone()
    losses = stage.optimise(scene, target, 5, "test", keep_best=keep_best)
    final = float(((stage._render(scene) - target) ** 2).mean())
    if keep_best:
        assert final <= min(losses) + 1e-9
        assert torch.equal(scene.paths[1].points, start)
    else:
        assert final > 10 * losses[0]  # without it the steps end far from the square


def test_live_has_its_n_paths_on_an_image_that_needs_fewer(tmp_path):
    picture = np.full((32, 32, 3), 255, np.uint8)
    picture[8:20, 10:24] = (200, 30, 40)  # one flat shape: a region or two, then none left
    Image.fromarray(picture).save(tmp_path / "flat.png")
    metrics = run_pipeline(tmp_path / "run", tmp_path / "cache", f"input={tmp_path / 'flat.png'}", *FAST,
                           "method=live", "num_paths=24", "baselines.iterations=12")
    assert metrics["num_paths"] == 24 and "paths_note" not in metrics

"""Stage I: segmentation, layering, Douglas-Peucker init, structure optimisation, colours."""
from __future__ import annotations

import json
import logging
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch
from PIL import Image

from conftest import FAST, run_pipeline
from stages.color import DominantColour, MseColour
from stages.init_paths import MAX_MISFIT, DouglasPeuckerInit, outline_tolerance, trace_path
from stages.layer_masks import LayerMasks, select_structure
from stages.masks import clean, pack, pieces_of_labels
from stages.segment import FelzenszwalbSegmenter, HierarchicalSegmenter, load_masks, merge_regions
from stages.structure import StructureOptimizer
from vector.raster import composite, coverage
from vector.scene import Scene
from vector.svg import from_svg

SIZE = 64
yy, xx = np.mgrid[:SIZE, :SIZE]


def disc(cy, cx, r):
    return (yy - cy) ** 2 + (xx - cx) ** 2 < r * r


def box(y0, x0, y1, x1):
    return (yy >= y0) & (yy < y1) & (xx >= x0) & (xx < x1)


def segmented(masks, levels=None):
    masks = np.stack(masks)
    return {"masks": pack(masks), "mask_level": np.array(levels or [0] * len(masks)), "canvas": [SIZE, SIZE]}


def layered(masks, levels=None):
    out = LayerMasks().run(masks=segmented(masks, levels))
    return load_masks(out), out["mask_layer"]


# -- segmentation ------------------------------------------------------------------------
def test_holes_are_filled_and_pieces_split_even_at_corners():
    ring = disc(32, 32, 18) & ~disc(32, 32, 8)
    corner = box(0, 0, 10, 10) & ~box(3, 3, 6, 6)  # touches the top-left pixel, has a hole
    pieces = clean(ring | box(56, 56, 64, 64) | corner, min_area=10)
    assert len(pieces) == 3
    assert any(np.array_equal(p, disc(32, 32, 18)) for p in pieces)
    assert any(np.array_equal(p, box(0, 0, 10, 10)) for p in pieces)  # not the whole canvas
    assert [int(p.sum()) for p in pieces] == sorted((int(p.sum()) for p in pieces), reverse=True)
    assert pieces_of_labels(np.where(box(0, 0, 2, 2), 0, -1), min_area=10) == []  # tiny: dropped


@pytest.mark.parametrize("segmenter", [FelzenszwalbSegmenter(), HierarchicalSegmenter()])
def test_segmenters_find_the_shapes(segmenter):
    image = np.full((SIZE, SIZE, 3), 0.9, np.float32)
    image[box(8, 8, 40, 40)] = (0.8, 0.1, 0.1)
    image[disc(46, 44, 12)] = (0.1, 0.2, 0.8)
    out = segmenter.run(levels={"levels": np.stack([image, image])})
    masks = load_masks(out)
    assert len(masks) == len(out["mask_level"]) > 0
    for shape in (box(8, 8, 40, 40), disc(46, 44, 12)):
        best = max(np.sum(m & shape) / np.sum(m | shape) for m in masks)
        assert best > 0.9


def test_merge_regions_gives_nested_partitions():
    image = np.zeros((SIZE, SIZE, 3), np.float32)
    image[:, 32:] = 0.1
    image[32:, :] += 0.5
    labels = (yy // 16) * 4 + xx // 16  # 16 squares
    fine, coarse = merge_regions(labels, image, [0.05, 0.3])
    assert len(np.unique(fine)) == 4 and len(np.unique(coarse)) == 2
    for value in np.unique(fine):  # every fine region lies inside one coarse region
        assert len(np.unique(coarse[fine == value])) == 1


def test_felzenszwalb_with_several_scales_gives_nested_masks():
    image = np.full((SIZE, SIZE, 3), 0.9, np.float32)
    image[box(8, 8, 48, 48)] = (0.50, 0.20, 0.20)
    image[box(8, 8, 28, 48)] = (0.52, 0.20, 0.20)  # a slightly different part of the square
    scales = (20, 300000)  # the coarse one joins the two parts, not the background
    single = [load_masks(FelzenszwalbSegmenter(scale=s, min_size=50).run(image={"image": image})) for s in scales]
    both = load_masks(FelzenszwalbSegmenter(scale=list(scales), min_size=[50, 50]).run(image={"image": image}))
    assert len(both) == len(single[0]) + len(single[1])
    whole, part = box(8, 8, 48, 48), box(8, 8, 28, 48)
    best = lambda shape, masks: max(np.sum(m & shape) / np.sum(m | shape) for m in masks)  # noqa: E731
    assert best(part, single[0]) > 0.9 and best(whole, single[0]) < 0.9  # fine: the part only
    assert best(whole, single[1]) > 0.9 and best(part, single[1]) < 0.9  # coarse: the whole only
    assert best(whole, both) > 0.9 and best(part, both) > 0.9  # both scales: both, nested
    with pytest.raises(Exception, match="one per scale"):
        FelzenszwalbSegmenter(scale=[20, 300000], min_size=[50])


def test_empty_segmentation_falls_back_to_background(caplog):
    flat = np.full((1, SIZE, SIZE, 3), 0.5, np.float32)
    with caplog.at_level(logging.WARNING):
        out = FelzenszwalbSegmenter(min_area=10 ** 6).run(levels={"levels": flat})
    assert len(out["mask_level"]) == 0 and "only the background" in caplog.text
    masks = load_masks(LayerMasks().run(masks=out))
    assert masks.shape == (1, SIZE, SIZE) and masks.all()


# -- layering ------------------------------------------------------------------------
def test_nested_masks_make_three_layers():
    masks, layers = layered([box(8, 8, 56, 56), disc(32, 32, 10)])
    assert layers.tolist() == [0, 1, 2]
    assert masks[0].all()


def test_near_duplicate_is_dropped():
    masks, layers = layered([box(8, 8, 40, 40), box(8, 8, 40, 41)])
    assert layers.tolist() == [0, 1]


def test_disjoint_discs_share_a_layer():
    _, layers = layered([disc(16, 16, 10), disc(46, 46, 10)])
    assert layers.tolist() == [0, 1, 1]


def test_larger_mask_swallowing_a_coarser_one_is_dropped():
    # The coarse level gave a small disc; a finer level's larger mask covers most of it
    # but is not a near-duplicate, so it is dropped.
    coarse, fine = disc(30, 30, 8), box(18, 18, 46, 40)
    _, layers = layered([coarse, fine], levels=[4, 0])
    assert layers.tolist() == [0, 1]


def test_budget_keeps_the_largest_masks():
    masks = [disc(10 + 20 * (i // 3), 10 + 20 * (i % 3), 3 + i % 4) for i in range(9)]
    out = LayerMasks().run(masks=segmented(masks))
    indices, layers = select_structure(out, budget=5)  # background + 4
    kept = load_masks(out)[indices]
    assert len(kept) == 5 and indices[0] == 0 and list(indices) == sorted(indices)
    areas = sorted((int(m.sum()) for m in masks), reverse=True)[:4]
    assert sorted((int(m.sum()) for m in kept[1:]), reverse=True) == areas
    assert layers[0] == 0 and set(layers.tolist()) == set(range(layers.max() + 1))


# -- Douglas-Peucker initialisation -----------------------------------------------------
def coverage_of(points, size=SIZE):
    return coverage([points], size, size).masks()[0].numpy() >= 0.5


def test_disc_init_matches_its_mask():
    mask = disc(30.5, 33.5, 18)
    drawn = coverage_of(trace_path(mask, epsilon=5.0 * SIZE / 512, bridge_width=1))
    assert np.sum(drawn & mask) / np.sum(drawn | mask) >= 0.95


def test_the_outline_tolerance_scales_with_the_canvas_up_to_half_a_pixel():
    assert outline_tolerance(1.0, 128 / 512) == pytest.approx(0.25)
    assert outline_tolerance(1.0, 256 / 512) == pytest.approx(0.5)
    assert outline_tolerance(1.0, 1024 / 512) == MAX_MISFIT == 0.5  # not 2 px at 1024
    rows, cols = np.ogrid[:256, :256]
    big = (rows - 128.3) ** 2 + (cols - 127.6) ** 2 < 100.0 ** 2  # a larger canvas: more segments, not a looser fit
    loose, capped = (trace_path(big, 1.0, 1, "curves", t).shape[0] for t in (2.0, outline_tolerance(1.0, 2.0)))
    assert capped > loose


@pytest.mark.parametrize("mask", [
    disc(32, 32, 20) & ~disc(32, 32, 9),                 # a ring
    disc(15, 15, 8) | disc(45, 48, 10),                  # two pieces
    np.ones((SIZE, SIZE), bool),                          # touches every border
    box(0, 0, SIZE, 3),                                   # a sliver on the border
    box(30, 30, 31, 31),                                  # a single pixel
])
def test_awkward_masks_give_one_valid_closed_path(mask):
    points = trace_path(mask, epsilon=1.0, bridge_width=1)
    assert points.ndim == 2 and points.shape[0] >= 9 and points.shape[0] % 3 == 0
    assert torch.isfinite(points).all()
    drawn = coverage_of(points)
    assert np.sum(drawn & mask) / np.sum(drawn | mask) > 0.5


def test_ring_keeps_its_hole_and_full_mask_covers_the_border():
    ring = disc(32, 32, 20) & ~disc(32, 32, 9)
    assert not coverage_of(trace_path(ring, 1.0, 1))[32, 32]
    full = coverage(trace_path(np.ones((SIZE, SIZE), bool), 1.0, 1)[None].unbind(0), SIZE, SIZE).masks()[0]
    assert torch.all(full > 0.999)


def test_init_stage_colours_paths_by_the_mean_under_their_mask():
    image = np.zeros((SIZE, SIZE, 3), np.float32)
    image[box(10, 10, 30, 30)] = (0.2, 0.4, 0.6)
    out = LayerMasks().run(masks=segmented([box(10, 10, 30, 30)]))
    scene = Scene.from_arrays(DouglasPeuckerInit(num_paths=10).run(layers=out, image={"image": image}))
    assert len(scene) == 2 and [p.layer for p in scene.paths] == [0, 1]
    assert torch.allclose(scene.paths[1].fill, torch.tensor([0.2, 0.4, 0.6, 1.0]), atol=1e-6)


def test_flat_artwork_takes_the_flat_structure_budget():
    discs = [disc(10 + 20 * (i // 3), 10 + 20 * (i % 3), 4 + i % 3) for i in range(9)]
    out = LayerMasks().run(masks=segmented(discs))
    flat = np.ones((SIZE, SIZE, 3), np.float32)
    for i, mask in enumerate(discs):
        flat[mask] = (0.1 * i, 0.5, 0.9 - 0.1 * i)
    photo = np.random.default_rng(0).random((SIZE, SIZE, 3)).astype(np.float32)
    init = DouglasPeuckerInit(num_paths=40, structure_fraction=0.1, structure_fraction_flat=0.2)
    assert len(init.run(layers=out, image={"image": flat})["scene_layers"]) == 8   # 0.2 x 40
    assert len(init.run(layers=out, image={"image": photo})["scene_layers"]) == 4  # 0.1 x 40
    plain = DouglasPeuckerInit(num_paths=40, structure_fraction=0.1)
    assert len(plain.run(layers=out, image={"image": flat})["scene_layers"]) == 4


# -- structure optimisation ---------------------------------------------------------------
def synthetic():
    image = np.full((SIZE, SIZE, 3), 0.95, np.float32)
    square, ball = box(6, 6, 40, 44), disc(44, 42, 13)
    image[square] = (0.7, 0.2, 0.2)
    image[ball] = (0.2, 0.3, 0.8)
    layers = LayerMasks().run(masks=segmented([square, ball]))
    return image, layers


def test_structure_optimisation_raises_iou():
    image, layers = synthetic()
    # A coarse start (large epsilon) leaves room to improve.
    init = DouglasPeuckerInit(num_paths=10, epsilon=60.0).run(layers=layers, image={"image": image})
    out = StructureOptimizer(iterations=40).run(scene=init, layers=layers, image={"image": image})
    assert out["iou_after"][1:].mean() > out["iou_before"][1:].mean() + 0.02
    assert out["losses"][-1] < out["losses"][0]


def test_overlap_loss_reduces_overlap_within_a_layer():
    image = np.full((SIZE, SIZE, 3), 0.5, np.float32)
    left, right = box(10, 4, 54, 32), box(10, 32, 54, 60)
    layers = LayerMasks().run(masks=segmented([left, right]))
    scene = Scene.from_arrays(DouglasPeuckerInit(num_paths=10, epsilon=1.0).run(layers=layers, image={"image": image}))
    from vector.geometry import polygon_to_points
    # Start both paths wide, so that they overlap by 12 px columns.
    scene.paths[1].points = polygon_to_points([[4, 10], [38, 10], [38, 54], [4, 54]])
    scene.paths[2].points = polygon_to_points([[26, 10], [60, 10], [60, 54], [26, 54]])
    init = scene.to_arrays()

    def overlap(weight):
        out = StructureOptimizer(iterations=25, overlap_weight=weight, composite_weight=0.0).run(
            scene=init, layers=layers, image={"image": image})
        result = Scene.from_arrays(out)
        masks = coverage([p.points for p in result.paths], SIZE, SIZE).masks().numpy() >= 0.5
        return int(np.sum(masks[1] & masks[2]))

    assert overlap(2e-5) < overlap(0.0)


def test_a_canvas_above_max_size_is_optimised_shrunk_and_scaled_back():
    image, layers = synthetic()
    init = DouglasPeuckerInit(num_paths=10, epsilon=60.0).run(layers=layers, image={"image": image})
    full = StructureOptimizer(iterations=40).run(scene=init, layers=layers, image={"image": image})
    shrunk = StructureOptimizer(iterations=40, max_size=SIZE // 2).run(scene=init, layers=layers, image={"image": image})
    # The points come back in full-canvas pixels: the paths fit the full-size masks as well.
    assert shrunk["iou_after"][1:].mean() > shrunk["iou_before"][1:].mean() + 0.02
    assert abs(shrunk["iou_after"][1:].mean() - full["iou_after"][1:].mean()) < 0.05
    same = StructureOptimizer(iterations=40, max_size=SIZE).run(scene=init, layers=layers, image={"image": image})
    np.testing.assert_array_equal(same["scene_points"], full["scene_points"])  # not above: untouched


def test_structure_without_iterations_keeps_the_init():
    image, layers = synthetic()
    init = DouglasPeuckerInit(num_paths=10).run(layers=layers, image={"image": image})
    out = StructureOptimizer(iterations=0).run(scene=init, layers=layers, image={"image": image})
    np.testing.assert_array_equal(out["scene_points"], init["scene_points"])
    np.testing.assert_allclose(out["iou_after"], out["iou_before"])


# -- colours ------------------------------------------------------------------------------
def test_dominant_recovers_flat_colours_exactly():
    image, layers = synthetic()
    init = DouglasPeuckerInit(num_paths=10, epsilon=1.0).run(layers=layers, image={"image": image})
    scene = Scene.from_arrays(DominantColour(k=8).run(scene=init, image={"image": image}))
    assert torch.allclose(scene.paths[1].fill, torch.tensor([0.7, 0.2, 0.2, 1.0]), atol=1e-6)
    assert torch.allclose(scene.paths[2].fill, torch.tensor([0.2, 0.3, 0.8, 1.0]), atol=1e-6)
    assert all(p.frozen for p in scene.paths)


def test_mse_colours_lower_the_composite_error():
    image, layers = synthetic()
    init = DouglasPeuckerInit(num_paths=10, epsilon=1.0).run(layers=layers, image={"image": image})
    start = Scene.from_arrays(init)
    for p in start.paths:  # a bad start
        p.fill = torch.tensor([0.5, 0.5, 0.5, 1.0])
    fitted = Scene.from_arrays(MseColour(iterations=60, lr=0.05).run(scene=start.to_arrays(), image={"image": image}))

    def error(scene):
        cov = coverage([p.points for p in scene.paths], SIZE, SIZE)
        fills = torch.stack([p.fill for p in scene.paths])
        return float(((composite(cov, fills, torch.ones(3)) - torch.as_tensor(image)) ** 2).mean())

    assert error(fitted) < 0.3 * error(start)


# -- the stages together --------------------------------------------------------------
def test_structure_iterations_recompute_structure_and_colour_only(tmp_path, image_file):
    cache = tmp_path / "cache"
    first = run_pipeline(tmp_path / "a", cache, f"input={image_file}", *FAST)
    assert first["structure_paths"] == first["structure_masks"] >= 2
    run_pipeline(tmp_path / "b", cache, f"input={image_file}", *FAST, "structure.iterations=4")
    lineage = json.loads((tmp_path / "b" / "lineage.json").read_text())
    status = {name: record["status"] for name, record in lineage.items()}
    assert status == {"load": "hit", "simplify": "hit", "segment": "hit", "layer_masks": "hit",
                      "init_paths": "hit", "structure": "computed", "color": "computed", "refit": "computed",
                      "visual": "computed", "polish": "computed", "export": "computed", "reference_segment": "hit", "evaluate": "computed"}
    for name in ("structure.svg", "layers/structure_upto_0.png", "metrics.json"):
        assert (tmp_path / "b" / name).exists()
    metrics = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert {"num_masks", "structure_layers", "structure_paths", "structure_iou_before", "structure_iou_after"} <= set(metrics)


def _valid_svg(run_dir, num_paths):
    """The structure SVG's scene and background; the background path is its background layer."""
    scene, background, _ = from_svg((run_dir / "structure.svg").read_text())
    assert len(scene) <= num_paths // 2 - 1
    for path in scene.paths:
        assert path.num_segments >= 3 and torch.isfinite(path.points).all()
    return scene, background


@pytest.mark.parametrize("kind", ["flat", "tiny_regions", "holes_and_pieces"])
def test_awkward_images_give_a_valid_structure_svg(kind, tmp_path):
    rng = np.random.default_rng(0)
    if kind == "flat":
        pixels = np.full((48, 48, 3), 120, np.uint8)
    elif kind == "tiny_regions":
        pixels = rng.integers(0, 256, (16, 16, 3), dtype=np.uint8).repeat(4, 0).repeat(4, 1)  # 256 blocks
    else:
        pixels = np.full((64, 64, 3), 230, np.uint8)
        pixels[disc(32, 32, 24)] = (200, 30, 30)
        pixels[disc(32, 32, 10)] = (230, 230, 230)  # a hole
        pixels[box(2, 2, 10, 62)] = (20, 20, 160)   # touches three borders
        pixels = pixels.astype(np.uint8)
    path = tmp_path / "in.png"
    Image.fromarray(pixels).save(path)
    metrics = run_pipeline(tmp_path / "run", tmp_path / "cache", f"input={path}", *FAST, "canvas.size=64",
                           "num_paths=16")
    scene, background = _valid_svg(tmp_path / "run", 16)
    if kind == "flat":  # the background alone, in the image's colour
        assert metrics["structure_paths"] == 1 and metrics["structure_layers"] == 1
        assert len(scene) == 0 and np.allclose(background, 120 / 255, atol=2 / 255)
    else:
        assert len(scene) >= 1
    assert metrics["structure_layers"] <= 8
    ET.fromstring((tmp_path / "run" / "structure.svg").read_text())


def test_hidden_parts_are_completed_under_the_masks_in_front():
    from stages.init_paths import complete_hidden

    background = np.ones((SIZE, SIZE), bool)
    ball = disc(32, 30, 16)
    card = box(26, 28, 38, 62)          # a bar across the ball's right half
    crescent = ball & ~card             # what the segmentation sees of the ball
    out = complete_hidden(np.stack([background, crescent, card]))
    assert out[0].all() and np.array_equal(out[2], card)           # the front mask is as it was
    assert (out[1] & ball).sum() / (out[1] | ball).sum() > 0.9     # the ball is whole again ...
    assert not (out[1] & ~crescent & ~card).any()                  # ... and grew only under the card
    alone = complete_hidden(np.stack([background, crescent]))      # nothing in front: unchanged
    assert np.array_equal(alone[1], crescent)


def test_structure_fits_the_completed_masks(tmp_path, image_file):
    result = run_pipeline(tmp_path / "run", tmp_path / "cache", f"input={image_file}", *FAST, "init_paths.complete_hidden=true")
    assert result["structure_paths"] >= 2


def test_a_mask_of_the_colour_its_container_shows_is_a_piece_of_it():
    """A body (coarse level) with a finer piece of its own colour, an eye of another colour;
    and a black-outlined silhouette filled by white wool with a stray white curl: the curl is
    white like most of the silhouette, but the silhouette shows only its black outline."""
    image = np.full((SIZE, SIZE, 3), 0.9, np.float32)
    body, piece, eye = box(4, 4, 28, 28), box(20, 6, 26, 12), disc(10, 20, 4)
    image[body] = (0.9, 0.2, 0.2)
    image[eye] = (0.1, 0.1, 0.1)
    silhouette, wool, curl = box(34, 34, 62, 62), box(37, 37, 59, 59), box(35, 50, 37, 57) | box(35, 50, 40, 53)
    image[silhouette] = 0.0
    image[wool | curl] = 1.0
    curl = curl & ~wool
    masks = segmented([body, silhouette, wool, eye, piece, curl], [2, 2, 1, 1, 0, 0])
    drawn = load_masks(LayerMasks(same_colour=0.1).run(masks=masks, image={"image": image}))
    kept = [next(k for k, m in enumerate([body, silhouette, wool, eye, piece, curl]) if np.array_equal(d, m)) for d in drawn[1:]]
    assert kept == [0, 1, 2, 3, 5]  # the piece of the body goes
    off = load_masks(LayerMasks().run(masks=masks, image={"image": image}))
    assert len(off) == 7  # null: the paper's rule keeps it
    grain = np.random.default_rng(0).normal(0, 0.01, image.shape).astype(np.float32)
    photo = load_masks(LayerMasks(same_colour=0.1).run(masks=masks, image={"image": np.clip(image + grain, 0, 1)}))
    assert len(photo) == 7  # not flat artwork: a region of one median colour may still be a part


@pytest.mark.parametrize("width, shade, kept", [(2, 0.0, True), (2, 0.45, False), (6, 0.0, False)])
def test_a_part_of_its_containers_colour_that_a_drawn_line_runs_round_is_kept(width, shade, kept):
    """Line art: a grey body (a coarse level's mask, its lines absorbed) holding a pocket of
    its own grey that a black line ``width`` px wide runs round. The body shows its grey, as
    the pocket does, yet the line draws the pocket apart: it is one of the drawing's parts,
    not a piece of the body. Ringed by a line only a little darker than the grey (a seam, a
    shadow), or by a dark shape too thick for a line (an eye's rim beside a cheek), it is a
    piece and goes."""
    image = np.full((SIZE, SIZE, 3), 1.0, np.float32)
    body, pocket = box(8, 8, 56, 56), box(24, 24, 40, 34)
    image[body] = 0.7
    image[box(24 - width, 24 - width, 40 + width, 34 + width) & ~pocket] = shade
    masks = segmented([body, pocket], [2, 0])
    drawn = load_masks(LayerMasks(same_colour=0.1).run(masks=masks, image={"image": image}))
    assert [any(np.array_equal(d, m) for d in drawn) for m in (body, pocket)] == [True, kept]


def test_a_shape_is_not_completed_behind_a_part_on_its_outline():
    """A house's silhouette (a coarse level's wall and roof together) under its roof and a
    window; a mouth with two bars across it. The silhouette keeps the band of ``behind_outline``
    under the roof and all of the window; the bars would cut the mouth in three: it stays whole."""
    image = np.full((SIZE, SIZE, 3), 0.9, np.float32)
    walls, roof, window = box(30, 8, 60, 40), box(20, 4, 30, 44), box(40, 16, 48, 24)
    mouth, bars = box(8, 44, 20, 62), box(8, 50, 20, 52) | box(8, 56, 20, 58)
    image[walls], image[roof], image[window] = (0.8, 0.7, 0.3), (0.6, 0.2, 0.1), (0.2, 0.4, 0.9)
    image[mouth], image[bars] = (0.5, 0.5, 0.5), (0.1, 0.1, 0.1)
    silhouette = walls | roof
    masks = segmented([silhouette, mouth, roof, window, bars], [2, 2, 1, 1, 1])
    scale = SIZE / 512
    drawn = load_masks(LayerMasks(same_colour=0.1, behind_outline=2 / scale).run(masks=masks, image={"image": image}))
    from scipy import ndimage

    behind = drawn[1] & ~walls  # what the silhouette keeps of the roof: a band 2 px wide along the walls
    assert (drawn[1] & walls).sum() == walls.sum() and (behind & ~roof).sum() == 0
    assert box(28, 8, 30, 40).sum() <= behind.sum() and ndimage.distance_transform_edt(~walls)[behind].max() <= 2
    assert np.array_equal(drawn[2], mouth)
    assert [m.sum() for m in drawn[3:]] == [roof.sum(), window.sum(), bars.sum()]
    paper = load_masks(LayerMasks(same_colour=0.1).run(masks=masks, image={"image": image}))
    assert np.array_equal(paper[1], silhouette)

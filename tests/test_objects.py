"""True objects from an SVG source and the figures measured against them."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import FAST, REPO, run_cli
from pipeline import UserError
from shapes import square
from stages.evaluate import click_point, lod_figures, lod_renders, selection_figures
from stages.objects import SvgObjects, object_masks, visible_parts
from vector.geometry import polygon_to_points
from vector.scene import Scene

pytest.importorskip("resvg_py")

# Three objects on a 40 x 40 viewBox drawn at 160 px: a back square (inside a group whose
# transform moves it by (2, 2)), a square overlapping it from below right (less than 85 %
# of it inside the first), a triangle apart.
SOURCE = """<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 40 40">
  <metadata>nothing drawn</metadata>
  <g transform="translate(2 2)"><rect x="2" y="2" width="16" height="16" fill="#c33"/></g>
  <rect x="12" y="12" width="14" height="14" fill="#36c"/>
  <path d="M26 4 L38 4 L32 16 Z" fill="#3a3"/>
</svg>"""
SIZE = 160  # 4 px per unit: every square edge falls on a pixel border
SCALE = SIZE / 40
POLYGONS = [
    [[4, 4], [20, 4], [20, 20], [4, 20]],
    [[12, 12], [26, 12], [26, 26], [12, 26]],
    [[26, 4], [38, 4], [32, 16]],
]


def exact_scene() -> Scene:
    """The source's objects as structure paths, in the same order."""
    scene = Scene(SIZE, SIZE)
    for index, polygon in enumerate(POLYGONS):
        scene.append(polygon_to_points((np.array(polygon, float) * SCALE).tolist()), [0.2 * index, 0.5, 0.5, 1.0],
                     layer=1, role="structure")
    return scene


def test_objects_are_the_top_level_elements_with_their_transforms():
    masks = object_masks(SOURCE, SIZE, SIZE)
    assert masks.shape == (3, SIZE, SIZE)
    for mask, polygon in zip(masks, POLYGONS):
        xs, ys = zip(*polygon)
        rows, columns = np.nonzero(mask)
        # Each mask spans its shape's box (the group's translation applied), to a pixel.
        assert abs(columns.min() - min(xs) * SCALE) <= 1 and abs(columns.max() + 1 - max(xs) * SCALE) <= 1
        assert abs(rows.min() - min(ys) * SCALE) <= 1 and abs(rows.max() + 1 - max(ys) * SCALE) <= 1
    visible = visible_parts(masks)
    assert not (visible[0] & masks[1]).any()           # the front square hides part of the back one
    assert (visible[0] | (masks[0] & masks[1])).sum() == masks[0].sum()
    np.testing.assert_array_equal(visible[1:], masks[1:])


def test_a_single_group_is_opened_a_group_among_others_is_one_object_and_the_canvas_may_stretch():
    body = SOURCE[SOURCE.index("<g"):SOURCE.index("</svg>")]
    wrapped = f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 40 40"><g><g>{body}</g></g></svg>'
    np.testing.assert_array_equal(object_masks(wrapped, 64, 64), object_masks(SOURCE, 64, 64))
    paired = SOURCE.replace('<rect x="12"', '<g><rect x="12"').replace('fill="#3a3"/>', 'fill="#3a3"/></g>')
    masks = object_masks(paired, 64, 64)
    assert len(masks) == 2 and masks[1].sum() > object_masks(SOURCE, 64, 64)[1].sum()
    assert object_masks(SOURCE, 64, 32).shape == (3, 32, 64)
    # Illustrator's export: the drawing in a group inside a switch, after its private data.
    switched = (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 40 40"><switch>'
                f'<foreignObject requiredExtensions="http://ns.adobe.com/AdobeIllustrator/10.0/" width="1" height="1"/>'
                f'<g>{body}</g></switch></svg>')
    np.testing.assert_array_equal(object_masks(switched, 64, 64), object_masks(SOURCE, 64, 64))


def test_a_source_without_a_viewbox_spans_its_own_width_and_height():
    # Inkscape and Illustrator often write width and height alone: the user units are then
    # CSS pixels (30 mm = 113.4 px), and the drawing is fitted to the canvas all the same.
    from stages.objects import draw_svg

    bare = SOURCE.replace('viewBox="0 0 40 40"', 'width="40" height="40"')
    np.testing.assert_array_equal(object_masks(bare, 64, 64), object_masks(SOURCE, 64, 64))
    assert np.abs(draw_svg(bare, 64, 64) - draw_svg(SOURCE, 64, 64)).max() < 1e-6
    millimetres = SOURCE.replace('viewBox="0 0 40 40"', 'width="30mm" height="30mm"')
    masks = object_masks(millimetres, 113, 113)
    # 40 units of 113.4 drawn on 113 px: the triangle's middle at x = 32 px, not at 32 / 40 of the canvas.
    assert abs(np.nonzero(masks[2])[1].mean() - 32) < 1.5


def test_stage_finds_the_source_beside_the_image_and_keys_it_by_content(tmp_path):
    image = tmp_path / "drawing.png"
    image.write_bytes(b"")
    with pytest.raises(UserError, match="no SVG source"):
        SvgObjects(image=str(image))
    (tmp_path / "drawing.svg").write_text(SOURCE)
    stage = SvgObjects(image=str(image))
    artifact = stage.run(image={"image": np.zeros((64, 64, 3), np.float32)})
    assert len(artifact["mask_level"]) == 3 and artifact["canvas"] == [64, 64]
    elsewhere = tmp_path / "copy.svg"
    elsewhere.write_text(SOURCE)
    assert SvgObjects(source=str(elsewhere)).fingerprint() == stage.fingerprint()
    elsewhere.write_text(SOURCE.replace("#c33", "#c34"))
    assert SvgObjects(source=str(elsewhere)).fingerprint() != stage.fingerprint()
    (tmp_path / "broken.svg").write_text("<svg")
    with pytest.raises(UserError, match="not valid XML"):
        SvgObjects(source=str(tmp_path / "broken.svg"))


def test_click_point_is_the_most_interior_pixel():
    mask = np.zeros((20, 30), bool)
    mask[1:4, 2:28] = True     # a long thin bar, apart from ...
    mask[7:19, 9:21] = True    # ... a thick block, where the click goes
    x, y = click_point(mask)
    assert 13 <= x <= 17 and 11 <= y <= 15
    assert click_point(np.zeros((4, 4), bool)) is None


def test_selection_of_an_svg_made_of_exactly_the_objects_is_perfect():
    masks = object_masks(SOURCE, SIZE, SIZE)
    figures = selection_figures(exact_scene(), masks, visible_parts(masks), (1, 1, 1), "nonzero")
    assert len(figures["selection"]) == 3
    assert figures["edit_iou"] >= 0.97 and figures["select_iou"] >= 0.97 and figures["select_precision"] >= 0.97
    assert all(row["paths"] == 1 for row in figures["selection"])


def test_selection_that_takes_the_whole_canvas_scores_low():
    masks = object_masks(SOURCE, 64, 64)
    scene = Scene(64, 64)
    scene.append(square(0, 0, 64), [1, 1, 1, 1], layer=0, role="structure")  # the background alone
    scene.append(square(8, 8, 40), [0.5, 0.5, 0.5, 1], layer=1, role="visual")
    figures = selection_figures(scene, masks, visible_parts(masks), (1, 1, 1), "nonzero")
    assert figures["select_iou"] < 0.3 and figures["select_precision"] < 0.3 and figures["edit_iou"] < 0.3


def test_lod_figures_grow_worse_with_fewer_paths():
    scene = exact_scene()
    from vector.raster import render_scene

    target = render_scene(scene).detach().numpy()
    figures = lod_figures(lod_renders(scene, (1, 1, 1), "nonzero"), target)
    assert figures["lod_mse_25"] > figures["lod_mse_50"] > 0  # 1 path, then 2 of 3
    assert figures["structure_mse"] is None                   # nothing but structure: no split to measure
    scene.paths[2].role = "visual"
    split = lod_figures(lod_renders(scene, (1, 1, 1), "nonzero"), target)
    assert split["structure_mse"] == pytest.approx(figures["lod_mse_50"])


def test_cli_scores_a_vector_image_against_its_objects(tmp_path):
    out = tmp_path / "run"
    result = run_cli(f"input={REPO / 'data' / 'house.png'}", *FAST, "num_paths=16", "evaluation/segmenter=svg",
                     f"hydra.run.dir={out}", cache=tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("edit_iou", "select_iou", "select_precision", "lod_mse_25", "lod_mse_50", "structure_mse"):
        assert isinstance(metrics[key], float) and 0 <= metrics[key] <= 1, key
    assert metrics["selection"] and metrics["vec"] is not None
    assert {p.name for p in (out / "lod").glob("*.png")} == {"first_25.png", "first_50.png", "structure.png"}
    missing = run_cli(*FAST, "evaluation/segmenter=svg", f"hydra.run.dir={tmp_path / 'photo'}", cache=tmp_path / "cache")  # the sample photo has none
    assert missing.returncode == 2 and "no SVG source" in missing.stderr and "Traceback" not in missing.stderr


def test_background_repaints_count_paths_of_the_background_colour_on_the_background():
    from stages.evaluate import background_repaints
    from vector.raster import render_scene, scene_masks

    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), [1, 1, 1, 1], layer=0)                 # the background
    scene.append(square(16, 16, 32), [0.6, 0.2, 0.6, 1], layer=1)           # the object
    scene.append(square(24, 24, 8), [1, 1, 1, 1], layer=2, role="visual")   # its own white part
    target = render_scene(scene).detach().numpy()
    assert background_repaints(scene, scene_masks(scene), target) == 0
    scene.append(square(2, 2, 10), [0.98, 1, 1, 1], layer=2, role="visual")  # white drawn on the white
    assert background_repaints(scene, scene_masks(scene), target) == 1
    noisy = np.random.default_rng(1).random((64, 64, 3))
    assert background_repaints(scene, scene_masks(scene), noisy) is None

"""Editing with the layers: selection, recolouring, levels of detail, the layers page."""
from __future__ import annotations

import contextlib
import html.parser
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import FAST, REPO, run_pipeline
from shapes import disc, square
from vector.edit import (first_layers, first_paths, object_at, object_map, oklch_to_srgb, path_at, recolour, same_fill, shift_colour,
                         select_object, srgb_to_oklch)
from vector.geometry import polygon_to_points
from vector.raster import render_layers, render_scene, scene_masks
from vector.scene import Scene
from vector.svg import from_svg, to_svg


def object_scene() -> Scene:
    """Background; a red square (object A) with two details inside; a blue disc (B) with one;
    a detail that straddles both (belongs to neither)."""
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (0.95, 0.95, 0.9, 1), layer=0)
    scene.append(square(4, 4, 26), (0.8, 0.2, 0.2, 1), layer=1)                 # 1: A
    scene.append(disc(46, 44, 14), (0.2, 0.3, 0.8, 1), layer=1)                 # 2: B
    scene.append(square(8, 8, 6), (0.9, 0.6, 0.5, 1), layer=2, role="visual")   # 3: in A
    scene.append(disc(20, 20, 4), (0.5, 0.1, 0.1, 1), layer=2, role="visual")   # 4: in A
    scene.append(disc(46, 44, 5), (0.6, 0.7, 0.95, 1), layer=2, role="visual")  # 5: in B
    scene.append(square(24, 24, 14), (0.3, 0.8, 0.3, 1), layer=2, role="visual")  # 6: straddles
    return scene


def test_select_returns_exactly_the_object():
    scene = object_scene()
    masks = scene_masks(scene)
    anchor = path_at(scene, 6.5, 25.5, masks)
    assert anchor == 1
    assert select_object(scene, anchor, masks=masks) == [1, 3, 4]
    assert select_object(scene, path_at(scene, 50.5, 50.5, masks), masks=masks) == [2, 5]
    assert path_at(scene, 1.5, 62.5, masks) == 0  # only the background there
    # A click on A where the straddling detail shows selects that detail, not A.
    assert object_at(scene, 26.5, 26.5, masks=masks) == [6] and object_at(scene, 6.5, 25.5, masks=masks) == [1, 3, 4]
    with pytest.raises(ValueError, match="outside"):
        path_at(scene, 70, 5, masks)


@pytest.mark.parametrize("build", ["object_scene", "face_scene", "no_structure"])
def test_the_object_map_is_object_at_at_every_pixel(build):
    scene = object_scene() if build == "object_scene" else face_scene()
    if build == "no_structure":  # another tool's SVG: every path a detail, and no background path
        scene = scene.select(lambda path: path is not scene.paths[0])
        for path in scene.paths:
            path.role = "visual"
    masks = scene_masks(scene)
    labels, objects = object_map(scene, masks)
    assert labels.shape == (64, 64) and len(set(map(tuple, objects))) == len(objects)
    assert (labels < 0).any() == (build == "no_structure")
    for row in range(64):
        for column in range(64):
            found = object_at(scene, column + 0.5, row + 0.5, masks=masks)
            assert (objects[labels[row, column]] if labels[row, column] >= 0 else []) == found


def face_scene() -> Scene:
    """Background; a yellow face (1) with a white eye (2, a structure path of its own) and a
    piece of the face's own colour (3) in front; a pupil in the eye (4), a freckle on the face (5)."""
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (0.95, 0.95, 0.9, 1), layer=0)
    scene.append(disc(32, 32, 26), (0.95, 0.8, 0.2, 1), layer=1)                 # 1: face
    scene.append(disc(22, 26, 7), (1.0, 1.0, 1.0, 1), layer=2)                    # 2: eye
    scene.append(square(36, 40, 8), (0.97, 0.79, 0.22, 1), layer=2)              # 3: a piece of the face
    scene.append(disc(22, 26, 3), (0.05, 0.05, 0.05, 1), layer=3, role="visual")  # 4: pupil, in the eye
    scene.append(disc(44, 30, 3), (0.8, 0.5, 0.2, 1), layer=3, role="visual")     # 5: freckle, on the face
    return scene


def test_select_leaves_nested_objects_out():
    scene = face_scene()
    masks = scene_masks(scene)
    face = path_at(scene, 32.5, 52.5, masks)
    assert face == 1
    # The eye and its pupil are an object of their own; the face's own-coloured piece is the face.
    assert select_object(scene, face, masks=masks) == [1, 3, 5]
    assert select_object(scene, face, masks=masks, nested=True) == [1, 2, 3, 4, 5]
    assert object_at(scene, 22.5, 21.5, masks=masks) == [2, 4]
    # Painting the face's selection changes the face's visible pixels and nothing of the eye.
    painted = scene.clone()
    for k in select_object(scene, face, masks=masks):
        painted.paths[k].fill = torch.tensor([0.0, 0.0, 1.0, 1.0])
    with torch.no_grad():
        changed = ((render_scene(painted) - render_scene(scene)).abs().amax(-1) > 0.5).numpy()
    assert not changed[masks[2]].any()
    assert changed[masks[1] & ~masks[2]].mean() > 0.95


def sliver_scene() -> Scene:
    """Background; a blue body (1) with a sliver of its colour beside it (2) holding a
    detail (5); two squares of that colour, one apart (3), one touching the body's corner (4)."""
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (0.95, 0.95, 0.9, 1), layer=0)
    scene.append(square(4, 4, 28), (0.2, 0.5, 0.8, 1), layer=1)                                 # 1: body
    scene.append(polygon_to_points([[32, 6], [36, 6], [36, 30], [32, 30]]), (0.21, 0.5, 0.79, 1), layer=1)  # 2
    scene.append(square(44, 44, 10), (0.2, 0.5, 0.8, 1), layer=1)                               # 3: apart
    scene.append(square(30, 32, 8), (0.2, 0.5, 0.8, 1), layer=1)                                # 4: at a corner
    scene.append(square(33, 12, 2), (0.9, 0.9, 0.2, 1), layer=2, role="visual")                # 5: in the sliver
    return scene


def test_a_smaller_shape_of_the_objects_colour_beside_it_is_a_piece_of_it():
    scene = sliver_scene()
    masks = scene_masks(scene)
    assert select_object(scene, 1, masks=masks) == [1, 2, 5]
    assert object_at(scene, 12.5, 12.5, masks=masks) == [1, 2, 5]
    # A click on the sliver selects the sliver: the body is no piece of it.
    assert object_at(scene, 34.5, 20.5, masks=masks) == [2, 5]
    # Neither a shape apart nor one that only meets the body at a corner.
    assert object_at(scene, 48.5, 48.5, masks=masks) == [3]
    assert object_at(scene, 35.5, 37.5, masks=masks) == [4]
    labels, objects = object_map(scene, masks)
    assert objects[labels[12, 12]] == [1, 2, 5]


def test_oklch_round_trip():
    colours = np.random.default_rng(0).uniform(0.05, 0.95, (50, 3))
    np.testing.assert_allclose(oklch_to_srgb(srgb_to_oklch(colours)), colours, atol=1e-6)


def ears_scene() -> Scene:
    """Background; a head (1); two ears of one colour (2, 3), each with a detail (5, 6), and
    a nose of another colour (4)."""
    scene = Scene(64, 64)
    scene.append(square(-1, -1, 66), (0.95, 0.95, 0.9, 1), layer=0)
    scene.append(disc(32, 36, 18), (0.8, 0.6, 0.4, 1), layer=1)                    # 1: head
    scene.append(disc(12, 12, 8), (0.4, 0.2, 0.1, 1), layer=1)                     # 2: left ear
    scene.append(disc(52, 12, 8), (0.42, 0.21, 0.1, 1), layer=1)                   # 3: right ear
    scene.append(disc(32, 40, 4), (0.1, 0.1, 0.1, 1), layer=2)                     # 4: nose
    scene.append(disc(12, 12, 3), (0.6, 0.3, 0.2, 1), layer=2, role="visual")      # 5: in the left ear
    scene.append(disc(52, 12, 3), (0.6, 0.3, 0.2, 1), layer=2, role="visual")      # 6: in the right ear
    scene.append(square(16, 16, 10), (0.41, 0.2, 0.1, 1), layer=3, role="visual")  # 7: of their colour, across an ear's edge
    return scene


def test_same_fill_takes_in_every_object_of_the_anchors_colour():
    scene = ears_scene()
    masks = scene_masks(scene)
    left = object_at(scene, 7.5, 12.5, masks=masks)
    assert left == [2, 5]
    assert same_fill(scene, left, masks=masks) == [2, 3, 5, 6]  # not the head, the nose or a detail of that colour
    assert same_fill(scene, object_at(scene, 32.5, 40.5, masks=masks), masks=masks) == [4]  # the only one of its colour
    detail = object_at(scene, 17.5, 17.5, masks=masks)  # where the ear shows the detail that is not its own
    assert detail == [7] and same_fill(scene, detail, masks=masks) == detail


def test_recolour_shifts_the_hue_of_the_selection_only():
    scene = object_scene()
    before = [p.fill.clone() for p in scene.paths]
    recolour(scene, [1, 3, 4], hue=40)
    for index, (old, path) in enumerate(zip(before, scene.paths)):
        if index in (1, 3, 4):
            a, b = srgb_to_oklch(old[:3].numpy()), srgb_to_oklch(path.fill[:3].numpy())
            assert (b[2] - a[2]) % 360 == pytest.approx(40, abs=0.5)
            assert b[0] == pytest.approx(a[0], abs=2e-3)  # lightness kept
            assert path.fill[3] == old[3]
        else:
            assert torch.equal(path.fill, old)


def test_level_of_detail_renders_like_the_accumulated_layers():
    scene = object_scene()
    layers = render_layers(scene)
    for count in (1, 2, 3):
        cut, _, _ = from_svg(to_svg(first_layers(scene, count)))
        assert torch.allclose(render_scene(cut), layers[count - 1], atol=2.5 / 255)
    assert [p.id for p in first_paths(scene, 3).paths] == [0, 1, 2]


def edit(*args):
    return subprocess.run([sys.executable, str(REPO / "edit.py"), *map(str, args)], capture_output=True, text=True)


def test_cli_recolor_and_lod_keep_groups_and_ids(tmp_path):
    scene = object_scene()
    source = tmp_path / "scene.svg"
    source.write_text(to_svg(scene))
    chosen = edit("select", source, "--at", "6.5,25.5")
    assert chosen.returncode == 0 and chosen.stdout.split() == ["1", "3", "4"]
    out = tmp_path / "recoloured.svg"
    result = edit("recolor", source, "--at", "6.5,25.5", "--hue", "40", "-o", out)
    assert result.returncode == 0, result.stderr
    edited, _, _ = from_svg(out.read_text())
    assert [p.id for p in edited.paths] == [p.id for p in scene.paths]
    assert [p.layer for p in edited.paths] == [p.layer for p in scene.paths]
    assert 'inkscape:groupmode="layer"' in out.read_text()
    changed = [p.id for p, q in zip(edited.paths, scene.paths) if (p.fill - q.fill).abs().max() > 2 / 255]
    assert changed == [1, 3, 4]
    lod = tmp_path / "lod.svg"
    assert edit("lod", source, "--layers", "2", "-o", lod).returncode == 0
    assert len(from_svg(lod.read_text())[0]) == 3


def test_cli_recolor_on_the_background_recolours_the_background_layer(tmp_path):
    scene = object_scene().select(lambda path: path.id != 0)  # its background is the background layer
    source = tmp_path / "scene.svg"
    source.write_text(to_svg(scene, background=(0.9, 0.3, 0.3)))
    assert edit("select", source, "--at", "62.5,62.5").stdout.split() == ["background"]
    out = tmp_path / "recoloured.svg"
    assert edit("recolor", source, "--at", "62.5,62.5", "--hue", "120", "-o", out).returncode == 0
    edited, background, _ = from_svg(out.read_text())
    before, written, _ = from_svg(source.read_text())
    assert all(torch.equal(p.fill, q.fill) for p, q in zip(edited.paths, before.paths))
    assert np.allclose(background, shift_colour(written, 120), atol=1 / 255)
    assert np.abs(np.subtract(background, written)).max() > 0.2


def test_cli_select_nested(tmp_path):
    source = tmp_path / "face.svg"
    source.write_text(to_svg(face_scene()))
    assert edit("select", source, "--at", "32.5,52.5").stdout.split() == ["1", "3", "5"]
    assert edit("select", source, "--at", "32.5,52.5", "--nested").stdout.split() == ["1", "2", "3", "4", "5"]
    ears = tmp_path / "ears.svg"
    ears.write_text(to_svg(ears_scene()))
    assert edit("select", ears, "--at", "7.5,12.5", "--same-fill").stdout.split() == ["2", "3", "5", "6"]


@pytest.mark.parametrize("arguments, needle", [
    (["select", "{text}", "--at", "5,5"], "cannot be read"),
    (["select", "{svg}", "--at", "500,5"], "outside"),
    (["select", "{empty_spot}", "--at", "60,60"], "no path covers"),
    (["recolor", "{svg}", "--at", "5,5", "--hue", "abc", "-o", "{out}"], "invalid float"),
    (["recolor", "{svg}", "--at", "5,5", "--hue", "nan", "-o", "{out}"], "finite"),
    (["select", "{svg}", "--at", "five"], "X,Y"),
    (["select", "{missing}", "--at", "5,5"], "does not exist"),
])
def test_cli_bad_input_exits_2_with_one_line(arguments, needle, tmp_path):
    (tmp_path / "scene.svg").write_text(to_svg(object_scene()))
    small = Scene(64, 64)
    small.append(square(2, 2, 10), (0, 0, 0, 1))
    (tmp_path / "small.svg").write_text(to_svg(small, background=None))
    (tmp_path / "notes.svg").write_text("just some text")
    names = {"text": tmp_path / "notes.svg", "svg": tmp_path / "scene.svg", "empty_spot": tmp_path / "small.svg",
             "out": tmp_path / "o.svg", "missing": tmp_path / "nope.svg"}
    result = edit(*[a.format(**names) for a in arguments])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr


class _Checker(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.sources, self.stack, self.tags = [], [], set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        attrs = dict(attrs)
        for key in ("src", "href"):
            if key in attrs:
                self.sources.append(attrs[key])
        if tag not in ("meta", "img", "input", "br", "link"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes <{self.stack[-1] if self.stack else None}>"
        self.stack.pop()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    from PIL import Image

    from conftest import blocks_image

    root = tmp_path_factory.mktemp("layers")
    Image.fromarray(blocks_image(48)).save(root / "in.png")
    run_pipeline(root / "run", root / "cache", f"input={root / 'in.png'}", *FAST, "canvas.size=48", "num_paths=16")
    return root / "run"


def test_layers_page_is_valid_and_references_only_files_beside_it(run_folder):
    page = (run_folder / "layers.html").read_text()
    checker = _Checker()
    checker.feed(page)
    assert not checker.stack and {"html", "head", "body", "script", "input", "img"} <= checker.tags
    # Namespace names (xmlns="http://www.w3.org/2000/svg") are names, never fetched.
    assert "http" not in re.sub(r'xmlns(:\w+)?="[^"]*"', "", page)
    frames = eval(page.split("const frames = ")[1].split(";")[0])  # a JS array literal of strings
    for source in checker.sources + frames:
        assert not source.startswith(("/", "http")) and (run_folder / source).is_file()


@contextlib.contextmanager
def browser_page(path):
    """A headless Chromium page showing the local file ``path`` (skips without either)."""
    playwright = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    browser_path = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser_path is None:
        pytest.skip("no chromium on this machine")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        try:
            page = browser.new_page()
            page.goto(path.as_uri())
            yield page
        finally:
            browser.close()


FILLS = "Object.fromEntries([...document.querySelectorAll('#drawing path')].map(e => [e.id, e.getAttribute('fill')]))"


def click_pixel(page, scene, column, row):
    """Click the page's drawing at the centre of canvas pixel (column, row)."""
    drawing = page.locator("#drawing svg")
    box = drawing.bounding_box()
    drawing.click(position={"x": (column + 0.5) / scene.width * box["width"],
                            "y": (row + 0.5) / scene.height * box["height"]})


def changed_paths(page, before: dict) -> set:
    return {name for name, fill in page.evaluate(FILLS).items() if fill != before[name]}


def test_layers_page_click_recolours_exactly_the_object_under_the_pointer(run_folder):
    scene, _, _ = from_svg((run_folder / "final.svg").read_text())
    masks = scene_masks(scene)
    structure = [k for k, path in enumerate(scene.paths) if path.role == "structure"]
    anchor = structure[-1]  # the front-most structure path: click where it shows
    shown = masks[anchor] & ~np.any(masks[anchor + 1:], axis=0)
    row, column = np.argwhere(shown)[len(np.argwhere(shown)) // 2]
    expected = {f"path-{scene.paths[k].id}" for k in object_at(scene, column + 0.5, row + 0.5, masks=masks)}
    with browser_page(run_folder / "layers.html") as page:
        before = page.evaluate(FILLS)
        click_pixel(page, scene, column, row)
        assert changed_paths(page, before) == expected
        assert page.locator("#picked").inner_text().startswith(f"object of {len(expected)} paths")
        page.locator("#hue").fill("0")  # a hue turn of nothing gives the colours back
        assert page.evaluate(FILLS) == before
        page.locator("#hue").fill("120")
        assert changed_paths(page, before) == expected
        row, column = np.argwhere(~masks.any(0))[0]  # the background layer alone: every colour back
        click_pixel(page, scene, column, row)
        assert page.evaluate(FILLS) == before and page.locator("#picked").inner_text() == "no object picked"


def test_layers_page_same_fill_box_takes_every_object_of_the_fill(tmp_path):
    from stages.export import layers_page
    from vector.edit import object_map

    scene = Scene(64, 64)
    scene.append(square(4, 4, 20), (0.8, 0.2, 0.2, 1), layer=1)    # two red squares apart ...
    scene.append(square(40, 40, 20), (0.8, 0.2, 0.2, 1), layer=1)
    scene.append(disc(46, 14, 10), (0.2, 0.3, 0.8, 1), layer=1)    # ... and a blue disc
    scene.append(disc(14, 14, 4), (0.9, 0.6, 0.5, 1), layer=2, role="visual")  # a detail in the first square
    svg = to_svg(scene, (1.0, 1.0, 1.0))
    scene, _, _ = from_svg(svg)
    masks = scene_masks(scene)
    labels, objects = object_map(scene, masks)
    ids = lambda chosen: [f"path-{scene.paths[k].id}" for k in chosen]  # noqa: E731
    page_file = tmp_path / "layers.html"
    page_file.write_text(layers_page([4], svg, {"labels": labels, "paths": [ids(o) for o in objects],
                                                "same_fill": [ids(same_fill(scene, o, masks=masks)) for o in objects]}))
    with browser_page(page_file) as page:
        before = page.evaluate(FILLS)
        click_pixel(page, scene, 8, 20)
        assert changed_paths(page, before) == set(ids([0, 3]))
        page.locator("#samefill").check()
        assert changed_paths(page, before) == set(ids([0, 1, 3]))  # both squares, not the disc
        assert page.locator("#picked").inner_text().startswith("object of 3 paths")
        page.locator("#samefill").uncheck()
        assert changed_paths(page, before) == set(ids([0, 3]))


def test_layers_page_slider_in_a_headless_browser(run_folder):
    import json

    counts = json.loads((run_folder / "metrics.json").read_text())
    with browser_page(run_folder / "layers.html") as page:
        slider = page.locator("#slider")
        last = int(slider.get_attribute("max"))
        assert last + 1 == counts["num_layers"]
        assert page.locator("#frame").get_attribute("src") == f"layers/upto_{last}.png"
        slider.fill("0")
        assert page.locator("#frame").get_attribute("src") == "layers/upto_0.png"
        assert page.locator("#caption").inner_text().startswith("layers 0-0")
        assert page.evaluate("document.getElementById('frame').complete && document.getElementById('frame').naturalWidth") == 48
        slider.fill(str(last))
        assert f"{counts['num_paths']} paths" in page.locator("#caption").inner_text()

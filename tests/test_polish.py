"""The polish stage: all paths fitted once more, against the viewer's picture or the rasterizer's."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline import UserError
from shapes import square
from stages.polish import Polish
from vector.scene import Scene


def scene_with(x: float, colour=(0.2, 0.4, 0.8, 1.0)) -> Scene:
    scene = Scene(32, 32)
    scene.append(square(-1, -1, 34), (1.0, 1.0, 1.0, 1.0), layer=0, frozen=True)  # the backdrop
    scene.append(square(x, x, 12), colour, layer=1, frozen=True)
    scene.append(square(x + 14, 20, 5), (0.9, 0.1, 0.1, 1.0), layer=2, role="visual")
    return scene


def picture_of(scene: Scene) -> np.ndarray:
    return Polish().viewer_picture(scene).astype(np.float32)


def viewer_error(arrays: dict, target: np.ndarray) -> float:
    return float(((picture_of(Scene.from_arrays(arrays)) - target) ** 2).mean())


def test_no_steps_pass_the_scene_on_untouched():
    arrays = scene_with(9.0).to_arrays()
    out = Polish(iterations=0).run(scene=arrays, image={"image": picture_of(scene_with(8.4))})
    assert out is arrays


@pytest.mark.parametrize("against", ["viewer", "raster"])
def test_polish_moves_the_edges_onto_the_input_and_keeps_the_backdrop(against):
    target = picture_of(scene_with(8.4, (0.25, 0.45, 0.75, 1.0)))
    start = scene_with(9.0)
    arrays = {**start.to_arrays(), "rounds": [{"round": 0}]}
    out = Polish(iterations=40, against=against, lr_points=4.0, lr_colours=0.01).run(
        scene=arrays, image={"image": target})
    polished = Scene.from_arrays(out)
    assert out["rounds"] == [{"round": 0}]  # what the scene's stage said passes on
    assert [p.id for p in polished.paths] == [p.id for p in start.paths]
    assert torch.equal(polished.paths[0].points, start.paths[0].points)  # the backdrop stays
    corner = polished.paths[1].points[0]
    assert (corner - 8.4).abs().max() < (start.paths[1].points[0] - 8.4).abs().max() - 0.3
    assert viewer_error(out, target) < 0.5 * viewer_error(arrays, target)
    report = out["polish"]
    assert report["after"] < report["before"] and 0 < report["step"] <= 40
    if against == "viewer":
        assert report["before"] == pytest.approx(viewer_error(arrays, target), rel=1e-4)
        assert report["after"] == pytest.approx(viewer_error(out, target), rel=1e-4)


def test_polishing_the_structure_leaves_the_detail_paths_where_they_are():
    target = picture_of(scene_with(8.4))
    start = scene_with(9.0)
    start.paths[1].role = "structure"
    out = Scene.from_arrays(Polish(iterations=10, paths="structure", lr_points=4.0).run(
        scene=start.to_arrays(), image={"image": target}))
    assert torch.equal(out.paths[2].points, start.paths[2].points)  # the detail path
    assert not torch.equal(out.paths[1].points, start.paths[1].points)
    # A scene without structure paths (a baseline's) moves all of them.
    flat = scene_with(9.0)
    for path in flat.paths:
        path.role = "visual"
    out = Scene.from_arrays(Polish(iterations=10, paths="structure", lr_points=4.0).run(
        scene=flat.to_arrays(), image={"image": target}))
    assert not torch.equal(out.paths[1].points, flat.paths[1].points)


def test_the_kept_scene_is_never_worse_than_the_one_it_started_from():
    # A scene that already matches its input: steps can only stray, the start is kept.
    scene = scene_with(8.0)
    target = picture_of(scene)
    out = Polish(iterations=5, lr_points=50.0).run(scene=scene.to_arrays(), image={"image": target})
    assert out["polish"]["after"] <= out["polish"]["before"]
    assert viewer_error(out, target) <= viewer_error(scene.to_arrays(), target)


def test_bad_polish_options_are_refused():
    with pytest.raises(UserError, match="against"):
        Polish(against="screen")
    with pytest.raises(UserError, match="polish.paths"):
        Polish(paths="some")
    with pytest.raises(UserError, match="polish.iterations"):
        Polish(iterations=-1)

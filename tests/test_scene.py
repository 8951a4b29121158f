"""Scenes: ids, selection, freezing, and the array form stored in the cache."""
from __future__ import annotations

import torch

from pipeline.artifacts import read_artifact, write_artifact
from shapes import square, star
from vector.geometry import polygon_to_points
from vector.scene import Scene


def test_append_select_freeze_and_ids():
    scene = Scene(32, 24)
    a = scene.append(square(1, 1, 5), (1, 0, 0), layer=0)
    b = scene.append(star(10, 10, 5, 6), (0, 1, 0, 0.5), layer=1, role="visual")
    c = scene.insert(1, square(3, 3, 5), (0, 0, 1), layer=0)
    assert [p.id for p in scene.paths] == [a.id, c.id, b.id] == [0, 2, 1]
    assert a.fill.tolist() == [1.0, 0.0, 0.0, 1.0]
    visual = scene.select(lambda p: p.role == "visual")
    assert [p.id for p in visual.paths] == [1] and visual.paths[0] is b
    scene.freeze(lambda p: p.role == "structure")
    assert [p.frozen for p in scene.paths] == [True, True, False]
    assert scene.num_layers == 2 and scene.layers() == [0, 1]
    assert scene.by_id(2) is c


def test_scene_round_trips_through_artifact_files(tmp_path):
    scene = Scene(40, 30)
    scene.append(square(1, 1, 5), (1, 0, 0, 1), layer=0)
    scene.append(star(10, 10, 5, 7), (0, 1, 0, 0.5), layer=2, role="visual", frozen=True)
    names = write_artifact(scene.to_arrays(), tmp_path)
    back = Scene.from_arrays(read_artifact(tmp_path, names))
    assert (back.width, back.height) == (40, 30)
    for p, q in zip(scene.paths, back.paths):
        assert torch.equal(p.points, q.points) and torch.equal(p.fill, q.fill)
        assert (p.layer, p.role, p.id, p.frozen) == (q.layer, q.role, q.id, q.frozen)


def test_empty_scene_round_trips(tmp_path):
    names = write_artifact(Scene(8, 8).to_arrays(), tmp_path)
    assert len(Scene.from_arrays(read_artifact(tmp_path, names))) == 0


def test_polygon_to_points_makes_straight_segments():
    points = polygon_to_points([[0, 0], [3, 0], [3, 3]])
    assert points.shape == (9, 2)
    assert torch.allclose(points[1], torch.tensor([1.0, 0.0])) and torch.allclose(points[2], torch.tensor([2.0, 0.0]))
    assert torch.allclose(points[8], torch.tensor([1.0, 1.0]))  # 2/3 of the way from (3,3) to (0,0)

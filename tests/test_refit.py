"""The structure refit moves coloured structure edges onto the input's, and only them."""
from __future__ import annotations

import numpy as np
import torch

from shapes import square
from stages.refit import StructureRefit
from vector.raster import render_scene
from vector.scene import Scene


def test_refit_moves_an_edge_half_a_pixel_onto_the_image():
    target_scene = Scene(48, 48)
    target_scene.append(square(-1, -1, 50), (1.0, 1.0, 1.0, 1.0), layer=0)
    target_scene.append(square(12.5, 12.5, 20), (0.2, 0.3, 0.7, 1.0), layer=1)
    target = render_scene(target_scene).detach().numpy()
    traced = target_scene.clone()
    traced.paths[1].points = square(12.0, 12.0, 21.0)     # pixel-aligned: half a pixel too big
    traced.freeze()
    arrays = {**traced.to_arrays(), "quantised": target}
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

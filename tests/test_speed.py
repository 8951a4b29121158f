"""What makes Stage II faster must not change what it computes: the joined frozen coverage,
the optimiser, the plateau stop; and the SVG written at the input's own size."""
from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from PIL import Image

from shapes import disc, square, star
from stages.visual import VisualRefinement
from test_stage2 import refinement, simple_scene
from vector.optim import Adam
from vector.raster import FrozenPart, composite, composite_box, coverage, removal_change
from vector.scene import Scene


def _scene_with_a_path_behind_the_structure() -> Scene:
    scene = simple_scene()  # the frozen backdrop square, then:
    scene.append(square(30, 30, 20), (0.8, 0.3, 0.1, 1.0), layer=1, frozen=True)
    scene.append(square(8, 8, 20), (0.2, 0.4, 0.8, 0.9), layer=2, role="visual")
    scene.insert(1, square(25, 20, 20), (0.1, 0.7, 0.2, 1.0), layer=1, role="visual")  # behind the frozen one
    return scene


def test_joined_coverage_gives_the_gradients_of_the_whole_scene():
    scene = _scene_with_a_path_behind_the_structure()
    target = torch.rand(64, 64, 3, generator=torch.Generator().manual_seed(0))
    fills = torch.stack([p.fill for p in scene.paths])
    movable = [k for k, p in enumerate(scene.paths) if not p.frozen]

    def gradients(joined: bool):
        points = [p.points if p.frozen else p.points.clone().requires_grad_() for p in scene.paths]
        if joined:
            frozen = FrozenPart(points, fills, [k in movable for k in range(len(scene))], 64, 64, torch.ones(3))
            assert frozen.moving == movable
            image = composite(frozen.coverage([points[k] for k in movable]), fills, frozen.backdrop)
        else:
            image = composite(coverage(points, 64, 64), fills, torch.ones(3))
        ((image - target) ** 2).mean().backward()
        return image.detach(), [points[k].grad for k in movable]

    whole, whole_grads = gradients(False)
    parts, part_grads = gradients(True)
    assert torch.allclose(whole, parts, atol=1e-7)
    for a, b in zip(whole_grads, part_grads):
        assert a.abs().sum() > 0 and torch.allclose(a, b, atol=1e-9)


def test_stage_two_steps_are_unchanged_by_the_cached_frozen_part():
    """Optimising the scene above (a visual path behind a frozen one) moves the same points as
    a plain optimisation of all paths with the frozen ones held still."""
    scene = _scene_with_a_path_behind_the_structure()
    target = torch.full((64, 64, 3), 0.5)
    reference = Scene(64, 64, [p for p in scene.paths])
    points = [p.points if p.frozen else p.points.clone().requires_grad_() for p in reference.paths]
    movable = [k for k, p in enumerate(reference.paths) if not p.frozen]
    fills = torch.stack([p.fill for p in reference.paths])
    moving_fills = fills[movable].clone().requires_grad_()
    optimizer = Adam([{"params": [points[k] for k in movable], "lr": 1.0}, {"params": [moving_fills], "lr": 0.01}],
                     betas=(0.9, 0.9), eps=1e-6)
    for _ in range(4):
        optimizer.zero_grad()
        image = composite(coverage(points, 64, 64), fills.index_put((torch.tensor(movable),), moving_fills), torch.ones(3))
        ((image - target) ** 2).mean().backward()
        optimizer.step()
        with torch.no_grad():
            moving_fills.clamp_(0.0, 1.0)
    refinement().optimise(scene, target, 4, "joined")
    for k in movable:
        assert torch.allclose(scene.paths[k].points, points[k].detach(), atol=1e-5)


def test_a_box_of_the_composite_and_the_change_without_one_path_match_the_whole_render():
    points = [star(20, 24, 14, 6, seed=1), disc(34, 30, 12), square(10, 36, 22), disc(48, 12, 9), square(70, 70, 5)]
    fills = torch.tensor([[0.9, 0.2, 0.1, 1.0], [0.1, 0.6, 0.9, 0.7], [0.3, 0.9, 0.2, 0.8], [1.0, 1.0, 0.0, 1.0],
                          [0.0, 0.0, 0.0, 1.0]])  # the last path is off the canvas
    cov = coverage(points, 64, 48)
    image = torch.rand(48, 64, 3, generator=torch.Generator().manual_seed(3))
    for background in (torch.tensor([1.0, 1.0, 1.0]), image, None):
        full = composite(cov, fills, background)
        for box in ((0, 0, 64, 48), (5, 7, 40, 30), cov.boxes[1]):
            x0, y0, x1, y1 = box
            assert torch.equal(composite_box(cov, fills, background, box), full[y0:y1, x0:x1])
        for k in range(len(points)):
            without = composite(cov.only([j != k for j in range(len(points))]), fills, background)
            expected = float((full - without).abs().double().sum())
            assert removal_change(cov, fills, background, k) == pytest.approx(expected, rel=1e-6, abs=1e-9)
        assert removal_change(cov, fills, background, 4) == 0.0
    assert removal_change(cov, fills, None, 0) > 10  # the star shows: removing it changes many pixels


def test_adam_matches_torch_optim_to_the_last_bit():
    torch.manual_seed(0)
    ours = [torch.randn(6, 2, requires_grad=True), torch.rand(3, 4, requires_grad=True)]
    theirs = [p.detach().clone().requires_grad_() for p in ours]
    mine = Adam([{"params": [ours[0]], "lr": 1.0}, {"params": [ours[1]], "lr": 0.01}], betas=(0.9, 0.9), eps=1e-6)
    reference = torch.optim.Adam([{"params": [theirs[0]], "lr": 1.0}, {"params": [theirs[1]], "lr": 0.01}],
                                 betas=(0.9, 0.9), eps=1e-6)
    for _ in range(30):
        for params, optimizer in ((ours, mine), (theirs, reference)):
            optimizer.zero_grad()
            (params[0].sin().sum() + (params[1] ** 3).sum()).backward()
            optimizer.step()
    assert all(torch.equal(a, b) for a, b in zip(ours, theirs))
    with pytest.raises(ValueError, match="learning rate"):
        Adam([torch.zeros(1, requires_grad=True)])


def test_plateau_stop_is_off_at_zero_and_stops_a_flat_loss():
    scene = simple_scene()
    scene.append(square(10, 10, 12), (0.2, 0.4, 0.8, 1.0), layer=1, role="visual")
    from vector.raster import render_scene

    target = render_scene(scene).detach().clone()  # already fitted: the loss stays at 0
    assert len(refinement(plateau_tolerance=0.0, plateau_window=3).optimise(scene, target, 20, "fixed")) == 20
    assert len(refinement(plateau_tolerance=0.01, plateau_window=3).optimise(scene, target, 20, "plateau")) == 6
    stage = refinement(plateau_tolerance=0.01, plateau_window=2)
    assert not stage.plateaued([4.0, 3.0, 2.0, 1.0])  # falling by half: keeps going
    assert stage.plateaued([1.0, 1.0, 0.999, 0.999])
    with pytest.raises(Exception, match="plateau"):
        refinement(plateau_tolerance=-1)


def test_the_svg_is_written_at_the_input_size_and_draws_the_canvas_render(tmp_path):
    resvg_py = pytest.importorskip("resvg_py")
    from conftest import FAST, run_pipeline

    picture = np.zeros((90, 150, 3), np.uint8)
    picture[:] = (230, 220, 200)
    picture[20:70, 30:80] = (40, 80, 200)
    yy, xx = np.mgrid[:90, :150]
    picture[(yy - 45) ** 2 + (xx - 112) ** 2 < 25 ** 2] = (200, 40, 40)
    path = tmp_path / "wide.png"
    Image.fromarray(picture).save(path)
    cache = tmp_path / "cache"
    shown = tmp_path / "shown"
    run_pipeline(shown, cache, f"input={path}", *FAST, "canvas.size=64", "num_paths=8")
    canvas = tmp_path / "canvas"
    run_pipeline(canvas, cache, f"input={path}", *FAST, "canvas.size=64", "num_paths=8", "export.size=canvas")
    big_svg = (shown / "final.svg").read_text()
    assert 'width="150" height="90"' in big_svg and 'viewBox="0 0 64 38"' in big_svg
    assert 'width="64" height="38"' in (canvas / "final.svg").read_text()

    def draw(svg: str) -> np.ndarray:
        png = bytes(resvg_py.svg_to_bytes(svg_string=svg))
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.float64) / 255.0

    big = draw(big_svg)
    assert big.shape == (90, 150, 3)
    # Brought back to the canvas by area averaging, the large drawing is the canvas render.
    shrunk = np.asarray(Image.fromarray((big * 255).round().astype(np.uint8)).resize((64, 38), Image.BOX),
                        np.float64) / 255.0
    mse = np.mean((shrunk - draw((canvas / "final.svg").read_text())) ** 2)
    assert 10 * np.log10(1 / mse) >= 30
    # Read back, the scene is in canvas pixels and remembers the size it is shown at.
    from vector.svg import from_svg, to_svg

    scene, _, _ = from_svg(big_svg)
    assert (scene.width, scene.height, scene.display) == (64, 38, (150, 90))
    assert 'width="150" height="90"' in to_svg(scene)


def _discs(size: int) -> np.ndarray:
    """Five discs with a dark stripe each, drawn at ``size`` px: one picture at any scale."""
    yy, xx = np.mgrid[:size, :size] / size
    picture = np.empty((size, size, 3))
    picture[:] = (0.95, 0.95, 0.92)
    for cx, cy, r, colour in [(0.3, 0.3, 0.18, (0.8, 0.2, 0.2)), (0.7, 0.35, 0.12, (0.2, 0.5, 0.8)),
                              (0.5, 0.72, 0.2, (0.2, 0.7, 0.3)), (0.2, 0.75, 0.08, (0.9, 0.7, 0.1)),
                              (0.8, 0.8, 0.1, (0.5, 0.2, 0.6))]:
        inside = (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
        picture[inside] = colour
        picture[inside & (np.abs(yy - cy) < 0.15 * r)] = np.array(colour) * 0.5
    return (picture * 255).astype(np.uint8)


def test_stage_two_uses_the_same_paths_at_128_256_and_512_px(tmp_path):
    from conftest import FAST, run_pipeline

    path = tmp_path / "discs.png"
    Image.fromarray(_discs(512)).save(path)
    counts = {size: run_pipeline(tmp_path / str(size), tmp_path / "cache", f"input={path}", *FAST,
                                 f"canvas.size={size}", "num_paths=40")["num_paths"] for size in (128, 256, 512)}
    # The budget's background path is written as the SVG's background layer.
    assert set(counts.values()) == {39}, counts


def _painted(rectangles):
    """The simple scene's render (64 px) with ``(y, x, height, width, rgb)`` rectangles on it."""
    from vector.raster import render_scene

    picture = render_scene(simple_scene()).detach().numpy().copy()
    for y, x, height, width, colour in rectangles:
        picture[y:y + height, x:x + width] = colour
    return picture.astype(np.float32)


def _refine(monkeypatch, remover, **options):
    stage = VisualRefinement(**{"num_paths": 12, "rounds": 5, "iterations": 2, "cleanup_iterations": 1, **options})
    monkeypatch.setattr(stage, "remove_invisible", lambda scene: remover(stage, scene))
    picture = _painted([(10, 10, 10, 10, (0.1, 0.2, 0.7)), (40, 30, 10, 14, (0.7, 0.2, 0.1))])
    return stage.run(scene=simple_scene().to_arrays(), image={"image": picture})


def test_middle_rounds_after_the_first_that_keep_nothing_skip_to_the_last(monkeypatch):
    def keep_the_oldest_detail(stage, scene):  # as on an image that is nearly done
        visual = [p for p in scene.paths if not p.frozen]
        keep = {min(visual, key=lambda p: p.id).id} if visual else set()
        count = len(scene.paths)
        scene.paths = [p for p in scene.paths if p.frozen or p.id in keep]
        return count - len(scene.paths)

    def rounds(share):
        result = _refine(monkeypatch, keep_the_oldest_detail, skip_after_idle=share)
        return [r["round"] for r in result["rounds"]], len(result["scene_ids"])

    assert rounds(0.0)[0] == [0, 1, 2, 3, 4]
    done, count = rounds(0.05)
    # Round 0's share does not decide it: with a larger budget it adds more and so keeps a
    # smaller share of the same survivors.
    assert done == [0, 1, 4] and count > 2  # the last round still adds its paths
    with pytest.raises(Exception, match="skip_after_idle"):
        VisualRefinement(num_paths=4, skip_after_idle=2)


def test_a_budget_beyond_what_the_image_needs_gives_the_same_svg():
    # Distinct sizes: the regions rank the same way in every run.
    squares = _painted([(y, x, 12 - k, 12 - k, (0.1 + 0.12 * k, 0.2, 0.8 - 0.1 * k)) for k, (y, x)
                        in enumerate([(4, 4), (4, 36), (24, 6), (24, 40), (44, 8), (44, 42)])])

    def refine(num_paths):
        stage = VisualRefinement(num_paths=num_paths, rounds=2, iterations=5, cleanup_iterations=1)
        return stage.run(scene=simple_scene().to_arrays(), image={"image": squares})

    # Six error regions: round 0 of a 10-path run would take 5 of them (0.6 of the 9 paths
    # missing), that of a 30-path run all six; a share of the regions is the same for both.
    small, large = refine(10), refine(30)
    assert small["rounds"][0]["added"] == large["rounds"][0]["added"] == 3
    assert len(small["scene_ids"]) < 10
    for name in ("scene_points", "scene_fills"):
        assert np.array_equal(np.asarray(small[name]), np.asarray(large[name])), name


def test_a_first_round_that_keeps_nothing_goes_straight_to_the_last(monkeypatch):
    def remove_all_detail(stage, scene):  # as on an image that the structure already draws
        count = len(scene.paths)
        scene.paths = [p for p in scene.paths if p.frozen]
        return count - len(scene.paths)

    # Whatever skip_after_idle: each middle round would start from the same scene as round 0.
    result = _refine(monkeypatch, remove_all_detail, skip_after_idle=0.0)
    assert [r["round"] for r in result["rounds"]] == [0, 4]
    assert len(result["scene_ids"]) > 2  # the last round adds its paths

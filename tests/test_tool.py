"""layervec as an installed tool: the command from anywhere, the Python API, batches,
tuning sweeps, and cache keys that follow the code."""
from __future__ import annotations

import csv
import gzip
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import FAST, blocks_image

import layervec
from pipeline.code import code_digest, code_sources, project_packages

TINY = (*FAST, "num_paths=6")


def test_the_api_gives_one_svg_for_a_path_a_pil_image_and_an_array(tmp_path, image_file):
    cache = tmp_path / "cache"
    from_path = layervec.vectorize(image_file, num_paths=6, canvas_size=32, overrides=FAST, cache_dir=cache)
    picture = Image.open(image_file)
    from_pil = layervec.vectorize(picture, num_paths=6, canvas_size=32, overrides=FAST, cache_dir=cache)
    from_array = layervec.vectorize(np.asarray(picture), num_paths=6, canvas_size=32, overrides=FAST, cache_dir=cache)
    assert from_path.svg.startswith("<?xml") and from_path.svg == from_pil.svg == from_array.svg
    assert from_path.metrics["num_paths"] == len(from_path.scene) <= 6
    assert sum(len(layer.path_ids) for layer in from_path.layers) == len(from_path.scene)
    assert [layer.index for layer in from_path.layers] == sorted(layer.index for layer in from_path.layers)
    folder = from_path.save(tmp_path / "saved")
    assert (folder / "final.svg").read_text() == from_path.svg
    assert json.loads((folder / "metrics.json").read_text())["mse"] == from_path.metrics["mse"]
    assert (folder / "final.png").is_file() and (folder / "lineage.json").is_file()


def test_the_api_leaves_the_callers_threads_as_it_found_them(tmp_path, image_file, monkeypatch):
    import torch

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        layervec.vectorize(image_file, num_paths=6, canvas_size=32, overrides=FAST, cache_dir=tmp_path / "cache")
        assert torch.get_num_threads() == 2 and "OMP_NUM_THREADS" not in os.environ
    finally:
        torch.set_num_threads(before)


def test_the_api_raises_a_one_line_user_error(tmp_path):
    with pytest.raises(layervec.UserError, match="does not exist") as missing:
        layervec.vectorize(tmp_path / "nothing.png", cache_dir=tmp_path / "cache")
    assert "\n" not in str(missing.value)
    with pytest.raises(layervec.UserError, match="shape"):
        layervec.vectorize(np.zeros((8, 8)), cache_dir=tmp_path / "cache")
    with pytest.raises(layervec.UserError):
        layervec.vectorize(blocks_image(), overrides=["simplifier=nonsense"], cache_dir=tmp_path / "cache")


def test_the_api_gives_the_cli_svg(tmp_path, image_file):
    from conftest import run_cli

    cache = tmp_path / "cache"
    out = tmp_path / "cli"
    result = run_cli(f"input={image_file}", *TINY, f"hydra.run.dir={out}", cache=cache)
    assert result.returncode == 0, result.stderr
    api = layervec.vectorize(image_file, num_paths=6, canvas_size=32, overrides=FAST, cache_dir=tmp_path / "other")
    assert api.svg == (out / "final.svg").read_text()


def _layervec(*args: str, cwd: Path, cache: Path) -> subprocess.CompletedProcess:
    command = shutil.which("layervec")
    if command is None:
        pytest.skip("the layervec command is not installed (pip install -e .)")
    env = dict(os.environ, LAYERVEC_CACHE_DIR=str(cache))
    return subprocess.run([command, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_a_batch_does_every_readable_image_and_fails_at_the_end(tmp_path):
    folder = tmp_path / "images"
    folder.mkdir()
    for seed in (1, 2):
        Image.fromarray(blocks_image(40, seed)).save(folder / f"icon{seed}.png")
    (folder / "broken.png").write_bytes(b"not a picture")
    (folder / "notes.txt").write_text("not an image: left alone")
    out = tmp_path / "batch"
    result = _layervec(f"input={folder}", *TINY, "objective=mse", "jobs=2", f"hydra.run.dir={out}", cwd=tmp_path,
                       cache=tmp_path / "cache")
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert errors[0].startswith("error: broken.png: ") and "not a readable image" in errors[0]
    assert errors[-1].startswith("error: 1 of 3 images failed") and len(errors) == 2
    assert "vectorizing" in result.stderr  # the progress bar
    for name in ("icon1", "icon2"):
        assert (out / name / "final.svg").is_file() and (out / name / "metrics.json").is_file()
    assert not (out / "broken").exists()
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [(Path(r["image"]).name, r["status"]) for r in rows] == [
        ("broken.png", "failed"), ("icon1.png", "done"), ("icon2.png", "done")]
    assert float(rows[1]["mse"]) == json.loads((out / "icon1" / "metrics.json").read_text())["mse"]
    assert "visual round" in (out / "icon1" / "layervec.log").read_text()  # each image keeps its own log
    # Side by side (two worker processes) or one after another in this process: the same SVGs.
    alone = tmp_path / "alone"
    result = _layervec(f"input={folder}/icon*.png", *TINY, "jobs=1", f"hydra.run.dir={alone}", cwd=tmp_path,
                       cache=tmp_path / "cache-alone")
    assert result.returncode == 0, result.stderr
    for name in ("icon1", "icon2"):
        assert (alone / name / "final.svg").read_text() == (out / name / "final.svg").read_text()


def test_batch_jobs_are_one_per_core_at_most_one_per_image():
    from layervec.batch import batch_jobs

    assert batch_jobs("auto", cores=2, images=5) == 2
    assert batch_jobs("auto", cores=8, images=3) == 3
    assert batch_jobs(4, cores=2, images=9) == 4
    for bad in (0, -2, "many", True):
        with pytest.raises(layervec.UserError):
            batch_jobs(bad, cores=2, images=3)


def test_the_command_runs_from_outside_the_checkout(tmp_path, image_file):
    result = _layervec(f"input={image_file}", *TINY, cwd=tmp_path, cache=tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    written = Path(result.stdout.strip().splitlines()[-1])
    assert written.name == "final.svg" and written.is_file() and tmp_path in written.parents
    help_text = _layervec("--help", cwd=tmp_path, cache=tmp_path / "cache").stdout
    assert "simplifier: " in help_text and "segmenter: " in help_text and help_text.startswith("layervec")
    bad = _layervec("num_paths=0", cwd=tmp_path, cache=tmp_path / "cache")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_an_optuna_sweep_returns_the_objective_and_its_best_parameters(tmp_path, image_file):
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper")
    sweep = tmp_path / "tune"
    result = _layervec("-m", "hydra/sweeper=optuna", "hydra.sweeper.n_trials=2", "hydra.sweeper.direction=minimize",
                       "hydra.sweeper.sampler.seed=0", "visual.lr_colours=interval(0.005,0.05)", f"input={image_file}",
                       *TINY, "objective=mse", f"hydra.sweep.dir={sweep}", cwd=tmp_path, cache=tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    import yaml

    best = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert set(best["best_params"]) == {"visual.lr_colours"} and 0.005 <= best["best_params"]["visual.lr_colours"] <= 0.05
    trials = [json.loads((sweep / str(n) / "metrics.json").read_text())["mse"] for n in (0, 1)]
    assert best["best_value"] == pytest.approx(min(trials))


def _write_project(root: Path, helper: str = "SCALE = 1", other: str = "X = 1") -> None:
    (root / "alpha").mkdir(exist_ok=True)
    (root / "beta").mkdir(exist_ok=True)
    (root / "gamma").mkdir(exist_ok=True)
    if not (root / "gamma" / "shapes.py").exists():
        (root / "gamma" / "shapes.py").write_text("SIDE = 1\n")
    (root / "alpha" / "__init__.py").write_text("")
    (root / "beta" / "__init__.py").write_text("")
    (root / "alpha" / "stage.py").write_text(textwrap.dedent("""\
        from alpha import helper
        import numpy

        def run():
            from beta.tools import twice  # an import inside a function counts too
            from gamma.shapes import SIDE  # a namespace package (no __init__.py)
            return twice(helper.SCALE) + SIDE
        """))
    (root / "alpha" / "helper.py").write_text(helper + "\n")
    (root / "beta" / "tools.py").write_text("def twice(x):\n    return 2 * x\n")
    (root / "alpha" / "unrelated.py").write_text(other + "\n")


def test_the_code_digest_follows_the_modules_a_stage_imports(tmp_path, monkeypatch):
    import pipeline.code

    monkeypatch.syspath_prepend(str(tmp_path))

    def digest():
        for cached in (code_digest, project_packages, pipeline.code._module_source):
            cached.cache_clear()
        for name in [m for m in sys.modules if m.split(".")[0] in ("alpha", "beta", "gamma")]:
            del sys.modules[name]
        return code_digest("alpha.stage")

    _write_project(tmp_path)
    first = digest()
    assert project_packages("alpha") >= {"alpha", "beta", "gamma"}
    _write_project(tmp_path, other="X = 2")
    assert digest() == first  # a module the stage never imports
    _write_project(tmp_path, helper="SCALE = 2")
    changed_helper = digest()
    assert changed_helper != first
    (tmp_path / "beta" / "tools.py").write_text("def twice(x):\n    return x + x\n")
    changed_tools = digest()
    assert changed_tools != changed_helper  # reached only through the import inside run()
    (tmp_path / "gamma" / "shapes.py").write_text("SIDE = 2\n")
    assert digest() != changed_tools


def test_the_evaluation_key_holds_the_vector_core_it_uses():
    # vector/ is a namespace package; a changed selection rule must not meet stored figures.
    assert {"vector.edit", "vector.raster", "vector.svg"} <= set(code_sources("stages.evaluate"))


def test_an_edited_stage_recomputes_it_and_its_dependants_only(tmp_path, image_file, monkeypatch):
    from conftest import run_pipeline
    import pipeline.code

    cache = tmp_path / "cache"
    args = (f"input={image_file}", *TINY)
    run_pipeline(tmp_path / "a", cache, *args)
    real = pipeline.code.code_digest

    def edited(module: str) -> str:  # as if stages/color.py had been changed
        return real(module) + ("-edited" if module == "stages.color" else "")

    monkeypatch.setattr(pipeline.code, "code_digest", edited)
    import pipeline.graph

    monkeypatch.setattr(pipeline.graph, "code_digest", edited)
    run_pipeline(tmp_path / "b", cache, *args)
    lineage = json.loads((tmp_path / "b" / "lineage.json").read_text())
    status = {name: record["status"] for name, record in lineage.items()}
    assert status["color"] == "computed"
    assert all(status[n] == "hit" for n in ("load", "simplify", "segment", "layer_masks", "init_paths", "structure"))
    assert all(status[n] == "computed" for n in ("refit", "visual", "export", "evaluate"))


def test_batch_inputs_take_a_folder_or_a_glob_and_leave_a_file_alone(tmp_path, image_file):
    from layervec.batch import batch_inputs, run_names

    folder = tmp_path / "icons"
    folder.mkdir()
    for name in ("b.png", "a.jpg", "a.png"):
        Image.fromarray(blocks_image(16)).save(folder / name)
    (folder / "readme.txt").write_text("no image")
    assert [p.name for p in batch_inputs(folder)] == ["a.jpg", "a.png", "b.png"]
    assert [p.name for p in batch_inputs(str(folder / "*"))] == ["a.jpg", "a.png", "b.png"]
    assert [p.name for p in batch_inputs(str(folder / "a.*"))] == ["a.jpg", "a.png"]
    assert run_names(batch_inputs(folder)) == ["a_jpg", "a_png", "b"]
    assert batch_inputs(image_file) is None and batch_inputs(None) is None
    with pytest.raises(layervec.UserError, match="holds no image"):
        batch_inputs(str(folder / "*.webp"))
    # An SVG is an input of its own, unless a raster of its name is there: then it is that
    # raster's source (its true objects).
    for name in ("a.svg", "c.svg"):
        (folder / name).write_text(SHAPES_SVG)
    (folder / "b.svgz").write_bytes(gzip.compress(SHAPES_SVG.encode()))
    assert [p.name for p in batch_inputs(folder)] == ["a.jpg", "a.png", "b.png", "c.svg"]
    assert [p.name for p in batch_inputs(str(folder / "*.svg"))] == ["a.svg", "c.svg"]
    assert [p.name for p in batch_inputs(str(folder / "b.svg*"))] == ["b.svgz"]


# A red square and a blue disc on a clear canvas twice as wide as high, 10 x 5 px of its own.
SHAPES_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 20 10" width="10" height="5">'
              '<circle cx="14" cy="5" r="4" fill="#0000ff"/><rect x="1" y="2" width="6" height="6" fill="#ff0000"/></svg>')


def test_an_svg_input_is_drawn_at_the_canvas_size_and_written_at_its_own(tmp_path):
    from stages.load import LoadImage, svg_size

    source = tmp_path / "shapes.svg"
    source.write_text(SHAPES_SVG)
    loaded = LoadImage(str(source), size=64).run()
    rgb = loaded["image"]
    assert rgb.shape == (32, 64, 3) and loaded["source_shape"] == [5, 10]
    assert 0.5 < loaded["clear"] < 0.9
    assert np.allclose(rgb[16, 44], (0, 0, 1), atol=1e-5) and np.allclose(rgb[16, 12], (1, 0, 0), atol=1e-5)
    assert np.allclose(rgb[1, 1], 1.0)  # clear, composited over white
    # Drawn for the canvas, not at its own 10 px and scaled up: the disc's rim is as sharp as
    # a viewer draws it at 64 px, a pixel or two between white and blue.
    edge = rgb[16, 50:62, 0]
    assert ((edge > 0.02) & (edge < 0.98)).sum() <= 2

    import xml.etree.ElementTree as ET
    size = lambda text: svg_size(ET.fromstring(text))  # noqa: E731
    assert size('<svg width="2in" height="72pt"/>') == (192, 96)
    assert size('<svg width="30mm" viewBox="0 0 4 2"/>') == pytest.approx((30 * 96 / 25.4, 15 * 96 / 25.4))
    assert size('<svg viewBox="0 0 36 36"/>') == (36, 36)
    assert size('<svg width="50%"/>') == size('<svg viewBox="0 0 inf 5"/>') == (100, 100)

    # A viewBox of another aspect than its frame is letterboxed in it, as a viewer shows it.
    framed = tmp_path / "framed.svg"
    framed.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="100" height="50" viewBox="0 0 10 10">'
                      '<rect width="10" height="10" fill="#f00"/></svg>')
    boxed = LoadImage(str(framed), size=64).run()
    assert boxed["image"].shape == (32, 64, 3) and boxed["clear"] == 0.5
    assert np.allclose(boxed["image"][16, 4], 1.0) and np.allclose(boxed["image"][16, 32], (1, 0, 0))

    packed = tmp_path / "shapes.svgz"  # gzip-compressed, as Inkscape saves it: the same pixels
    packed.write_bytes(gzip.compress(SHAPES_SVG.encode()))
    assert np.array_equal(LoadImage(str(packed), size=64).run()["image"], rgb)
    from stages.objects import SvgObjects
    assert SvgObjects(image=str(packed)).text == SHAPES_SVG  # its own source of true objects

    result = layervec.vectorize(source, num_paths=6, canvas_size=32, overrides=FAST, cache_dir=tmp_path / "cache")
    head = result.svg.split("<g", 1)[0]
    assert 'width="10" height="5"' in head and 'viewBox="0 0 32 16"' in head
    assert "<rect" not in head  # its clear canvas stays clear
    structure_head = result.files["structure.svg"].decode().split("<g", 1)[0]
    assert 'width="10" height="5"' in structure_head and "<rect" not in structure_head
    assert result.metrics["mse"] < 0.01
    # Its own objects are the true ones: the .svg beside an input is the input itself.
    judged = layervec.vectorize(source, num_paths=6, canvas_size=32, overrides=[*FAST, "evaluation/segmenter=svg"],
                                cache_dir=tmp_path / "cache")
    assert judged.metrics["edit_iou"] > 0.8


def test_a_picture_that_its_background_hides_is_named_in_a_warning(tmp_path, caplog):
    import logging

    from stages.load import decode

    rows, columns = np.mgrid[:40, :40]
    disc = (columns - 20) ** 2 + (rows - 20) ** 2 < 150
    pictures = {}
    for name, colour in {"white": (255, 255, 255), "red": (220, 30, 30)}.items():
        rgba = np.zeros((40, 40, 4), np.uint8)
        rgba[disc] = (*colour, 255)
        pictures[name] = tmp_path / f"{name}.png"
        Image.fromarray(rgba).save(pictures[name])
    Image.fromarray(np.full((40, 40, 3), 255, np.uint8)).save(tmp_path / "blank.png")

    def warned(path, background=(1.0, 1.0, 1.0)) -> bool:
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="stages.load"):
            decode(path, background)
        return any("canvas.background" in record.getMessage() for record in caplog.records)

    assert warned(pictures["white"])  # a white icon on a transparent canvas, composited over white
    assert not warned(pictures["white"], (0.0, 0.0, 0.0))
    assert not warned(pictures["red"])
    assert not warned(tmp_path / "blank.png")  # no transparency: a white picture is what it is


def test_a_transparent_input_gives_an_svg_whose_background_is_left_undrawn(tmp_path):
    rgba = np.zeros((32, 32, 4), np.uint8)
    rgba[6:26, 8:24] = (200, 40, 40, 255)
    composited = rgba[..., :3].copy()
    composited[rgba[..., 3] == 0] = 255  # the same picture over white, with no alpha
    settings = dict(num_paths=4, canvas_size=32, overrides=FAST, cache_dir=tmp_path / "cache")
    clear = layervec.vectorize(rgba, **settings)
    kept = layervec.vectorize(rgba, **{**settings, "overrides": [*FAST, "export.transparent=false"]})
    opaque = layervec.vectorize(composited, **settings)
    assert "<rect" not in clear.svg and 'id="background"' not in clear.svg
    assert "<rect" in kept.svg and "<rect" in opaque.svg
    # The structure stage's SVG follows the same rule, at the same size.
    structure = {name: result.files["structure.svg"].decode() for name, result in
                 (("clear", clear), ("kept", kept), ("opaque", opaque))}
    assert "<rect" not in structure["clear"] and "<rect" in structure["kept"] and "<rect" in structure["opaque"]
    heads = [svg.split("<g", 1)[0] for svg in (clear.svg, structure["clear"])]
    assert heads[0].split("<svg", 1)[1].split(">")[0] == heads[1].split("<svg", 1)[1].split(">")[0]
    paths = lambda svg: [line for line in svg.splitlines() if "<path" in line]  # noqa: E731
    assert paths(clear.svg) == paths(kept.svg) and paths(clear.svg)
    assert clear.metrics["mse"] == kept.metrics["mse"]
    assert abs(clear.metrics["svg_mse"] - kept.metrics["svg_mse"]) < 1e-4
    # But for what Stage II pays for hiding clear pixels (visual.clear_weight), the picture
    # is the one its composite over white gives.
    unweighted = layervec.vectorize(rgba, **{**settings, "overrides": [*FAST, "visual.clear_weight=0"]})
    assert paths(unweighted.svg) == paths(opaque.svg) and unweighted.metrics["mse"] == opaque.metrics["mse"]

    # An opaque white shape along the border of a clear canvas (a white dress between the
    # two sides of a grey veil) is drawn, though it has the colour of the background it is
    # composited over: over blue it stays white.
    from stages.objects import draw_svg

    dressed = np.zeros((32, 32, 4), np.uint8)
    dressed[6:26, 6:26] = (200, 40, 40, 255)
    dressed[25:, 2:30] = (128, 128, 128, 255)
    dressed[26:, 6:26] = (255, 255, 255, 255)
    result = layervec.vectorize(dressed, **{**settings, "num_paths": 12})
    over_blue = draw_svg(result.svg, 32, 32, (0.2, 0.4, 0.8))
    assert "<rect" not in result.svg and over_blue[27:, 8:24].min() > 0.8

    # A button filling its canvas, clear only in its corners (0.36 % of it), is transparent:
    # over a page its corners show the page.
    button = np.full((100, 100, 4), (40, 90, 200, 255), np.uint8)
    button[:3, :3, 3] = button[:3, -3:, 3] = button[-3:, :3, 3] = button[-3:, -3:, 3] = 0
    assert "<rect" not in layervec.vectorize(button, **settings).svg

    # A white shape on a clear canvas, composited over black: the SVG leaves the black out
    # and is judged over it, as the input was.
    white = rgba.copy()
    white[rgba[..., 3] > 0] = (255, 255, 255, 255)
    on_black = layervec.vectorize(white, **{**settings, "overrides": [*FAST, "canvas.background=[0,0,0]"]})
    assert "<rect" not in on_black.svg and 'fill="#ffffff"' in on_black.svg
    assert on_black.metrics["svg_mse"] < 0.01

"""Evaluation metrics, baselines as methods, experiments and the report."""
from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from omegaconf import OmegaConf
from PIL import Image

from conftest import FAST, REPO, blocks_image, compose_config, run_cli
from stages.evaluate import interactions, vec_misses, vector_compactness
from stages.export import image_metrics

METHODS = sorted(p.stem for p in (REPO / "conf" / "method").glob("*.yaml"))
EXPERIMENTS = sorted(p.stem for p in (REPO / "conf" / "experiment").glob("*.yaml"))


def test_image_metrics_known_answers():
    rng = np.random.default_rng(0)
    image = rng.random((32, 32, 3)) * 0.8
    same = image_metrics(image, image)
    assert same["mse"] == 0 and same["psnr"] == 99.0 and same["ssim"] == pytest.approx(1.0)
    shifted = image_metrics(image + 0.1, image)
    assert shifted["mse"] == pytest.approx(0.01, abs=1e-6)
    assert shifted["psnr"] == pytest.approx(20.0, abs=1e-3)
    assert shifted["ssim"] < 1.0


def _box(y0, x0, y1, x1, size=20):
    mask = np.zeros((size, size), bool)
    mask[y0:y1, x0:x1] = True
    return mask


def test_vec_counts_paths_inside_over_paths_interacting():
    mask = _box(0, 0, 10, 20)
    inside = _box(2, 2, 6, 6)
    half_out = _box(6, 2, 14, 6)       # half of it below the mask
    elsewhere = _box(14, 10, 18, 14)   # does not touch
    assert vector_compactness(np.stack([inside]), mask[None]) == [1.0]
    assert vector_compactness(np.stack([half_out]), mask[None]) == [0.0]
    assert vector_compactness(np.stack([inside, half_out, elsewhere]), mask[None]) == [0.5]
    assert np.isnan(vector_compactness(np.stack([elsewhere]), mask[None])[0])
    # A path with only a sliver in the mask does not interact with it above a touch share.
    sliver = _box(9, 10, 19, 14)  # 1 of its 10 rows inside
    assert vector_compactness(np.stack([inside, sliver]), mask[None], touch=0.2) == [1.0]


def test_vec_misses_tell_overlapping_objects_from_paths_across_them():
    shape, part = _box(0, 0, 12, 12), _box(2, 2, 6, 6)  # a part drawn on a shape
    objects = np.stack([shape, part])
    whole = shape.copy()                  # the shape drawn whole behind its part
    across = _box(8, 8, 16, 16)           # 16 of its 64 pixels in the shape, none in the part
    dot = _box(11, 11, 13, 13)            # 4 pixels, 1 in the shape
    assert vec_misses(np.stack([whole, part]), objects) == {"sliver": 0, "overlap": 1, "across": 0}
    assert vec_misses(np.stack([across]), objects) == {"sliver": 0, "overlap": 0, "across": 1}
    assert vec_misses(np.stack([dot]), objects, sliver_share=0.02) == {"sliver": 1, "overlap": 0, "across": 0}
    # Each miss is one that VeC counts: a path within every mask it touches is none.
    assert vec_misses(np.stack([part]), objects) == {"sliver": 0, "overlap": 0, "across": 0}
    assert vector_compactness(np.stack([whole, part]), objects) == [1.0, 0.5]
    counted = interactions(np.stack([whole, part]), objects)  # one count given to both
    assert vector_compactness(None, None, counted=counted) == [1.0, 0.5]
    assert vec_misses(np.stack([whole, part]), objects, counted=counted) == {"sliver": 0, "overlap": 1, "across": 0}


@pytest.mark.parametrize("method", METHODS)
def test_every_method_composes_and_instantiates(method, image_file):
    cfg = compose_config(f"method={method}", f"input={image_file}", "canvas.size=32")
    names = list(cfg.method.stages)
    assert names[0] == "load" and names[-1] == "evaluate" and "export" in names
    for name, spec in cfg.method.stages.items():
        node = OmegaConf.select(cfg, spec.config)
        assert node is not None and "_target_" in node, (method, name)
        if method == "vtracer" and name == "visual":
            pytest.importorskip("vtracer")
        assert callable(instantiate(node, _convert_="all").run)


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_composes(experiment, tmp_path):
    Image.fromarray(blocks_image(16)).save(tmp_path / "a.png")
    (tmp_path / "a.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 16 16"/>')
    if experiment == "objects":  # it takes only the images that have an SVG source beside them
        Image.fromarray(blocks_image(16)).save(tmp_path / "b.png")
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"+experiment={experiment}", f"dataset={tmp_path}"],
                      return_hydra_config=True)
    assert str(cfg.hydra.mode) in ("MULTIRUN", "RunMode.MULTIRUN")
    params = cfg.hydra.sweeper.params
    assert params["input"] == str(tmp_path / "a.png")
    assert len(params) >= 2


def test_live_steps_share_the_budget():
    from layervec.app import _live_steps

    assert _live_steps(750, 128, [8, 8, 16, 32, 64, 128]) == 150  # 5 blocks
    assert _live_steps(750, 256, [8, 8, 16, 32, 64, 128]) == 125  # 6 blocks
    assert _live_steps(750, 512, [8, 8, 16, 32, 64, 128]) == 93   # 8 blocks, the last size repeats


def test_experiment_end_to_end_and_report(tmp_path):
    import report

    data = tmp_path / "images"
    data.mkdir()
    Image.fromarray(blocks_image(32, seed=1)).save(data / "one.png")
    Image.fromarray(blocks_image(32, seed=2)[::-1]).save(data / "two.png")
    sweep = tmp_path / "sweep"
    result = run_cli("+experiment=compare_methods", f"dataset={data}", "method=layered,diffvg", "num_paths=8", *FAST,
                     "baselines.iterations=4", f"hydra.sweep.dir={sweep}", cache=tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    rows = report.build(sweep, sweep / "report")
    assert len(rows) == 4 and {r["method"] for r in rows} == {"layered", "diffvg"}
    assert {r["image"] for r in rows} == {"one", "two"}
    with open(sweep / "report" / "results.csv") as handle:
        table = list(csv.DictReader(handle))
    assert len(table) == 4 and set(report.COLUMNS) <= set(table[0])
    for row in table:
        assert 0 <= float(row["mse"]) < 1 and int(row["paths"]) <= 8
    page = (sweep / "report" / "index.html").read_text()
    sources = re.findall(r'src="([^"]+)"', page)
    assert sources and all((sweep / "report" / s).exists() for s in sources)
    pages = re.findall(r'href="([^"]+/layers\.html)"', page)  # every run's render links its layers page
    assert len(pages) == 4 and all((sweep / "report" / p).is_file() for p in pages)
    assert "<svg" in (sweep / "report" / "mse_by_paths.svg").read_text()
    assert "layered" in (sweep / "report" / "summary.md").read_text()


def test_swapping_the_vec_reference_recomputes_only_the_evaluation(tmp_path, image_file):
    from conftest import run_pipeline

    cache = tmp_path / "cache"
    coarse = run_pipeline(tmp_path / "a", cache, f"input={image_file}", "num_paths=8", *FAST)
    nested = run_pipeline(tmp_path / "b", cache, f"input={image_file}", "num_paths=8", *FAST,
                          "evaluation/segmenter=nested")
    lineage = json.loads((tmp_path / "b" / "lineage.json").read_text())
    assert {name for name, record in lineage.items() if record["status"] != "hit"} == {"reference_segment", "evaluate"}
    assert nested["mse"] == coarse["mse"] and nested["vec_masks"] != coarse["vec_masks"]
    # The nested masks hold the coarse partition's cells and coarser ones.
    reference = compose_config("evaluation/segmenter=nested").evaluation.segmenter
    assert list(reference.scale)[0] == compose_config().evaluation.segmenter.scale and len(reference.scale) == 3


def test_report_keeps_apart_the_settings_of_every_method():
    import report

    row = dict(image="a", num_paths=8, mse=0.01, psnr=20.0, ssim=0.5, paths=8, layers=1, seconds=1.0)
    rows = [dict(row, method=method, setting=f"evaluation/segmenter={reference}", vec=vec)
            for method in ("layered", "live") for reference, vec in (("coarse", 0.4), ("nested", 0.8))]
    table = report.summary_tables(rows)
    assert "| live [evaluation/segmenter=nested] | 8 | 1 |" in table and "80.0 ± 0.0" in table
    assert "| live [evaluation/segmenter=coarse] | 8 | 1 |" in table and "40.0 ± 0.0" in table


def test_report_of_an_empty_folder_says_so(tmp_path):
    import report

    with pytest.raises(report.ReportError, match="no finished run"):
        report.build(tmp_path, tmp_path / "out")


def test_svg_mse_is_the_written_svg_as_a_viewer_draws_it():
    pytest.importorskip("resvg_py")
    from stages.evaluate import Evaluate
    from stages.masks import pack

    # The render the project made is the input itself; the SVG written beside it is a red square on white.
    target = np.ones((32, 32, 3), np.float32)
    svg = ('<svg xmlns="http://www.w3.org/2000/svg" width="32" height="32" viewBox="0 0 32 32">'
           '<rect width="32" height="32" fill="#ffffff"/><path d="M 0 0 L 16 0 L 16 16 L 0 16 Z" fill="#ff0000"/></svg>')
    masks = np.zeros((1, 32, 32), bool)
    masks[0, :16, :16] = True
    figures = Evaluate(vec_masks=1).run({"final": target, "final.svg": svg}, {"image": target},
                                        {"masks": pack(masks), "canvas": (32, 32)})
    assert figures["mse"] == 0
    # A quarter of the canvas drawn red on white: green and blue off by 1 there.
    assert figures["svg_mse"] == pytest.approx(0.25 * 2 / 3, abs=1e-3)


def test_specks_are_the_paths_drawn_on_a_few_pixels():
    pytest.importorskip("resvg_py")
    from stages.evaluate import Evaluate
    from stages.masks import pack

    target = np.ones((32, 32, 3), np.float32)
    # In the object (the top-left quarter): a square of 64 px and a dot of 2 x 2 px. Outside
    # it, a dash of 3 x 1 px; half in it, a bar of 8 x 4 px. 1 px here is 256 px at 512.
    svg = ('<svg xmlns="http://www.w3.org/2000/svg" width="32" height="32" viewBox="0 0 32 32">'
           '<rect width="32" height="32" fill="#ffffff"/><path d="M 0 0 L 8 0 L 8 8 L 0 8 Z" fill="#ff0000"/>'
           '<path d="M 10 10 L 12 10 L 12 12 L 10 12 Z" fill="#0000ff"/>'
           '<path d="M 10 25 L 13 25 L 13 26 L 10 26 Z" fill="#00ff00"/>'
           '<path d="M 12 0 L 20 0 L 20 4 L 12 4 Z" fill="#ffff00"/></svg>')
    masks = np.zeros((1, 32, 32), bool)
    masks[0, :16, :16] = True
    segmentation = {"masks": pack(masks), "canvas": (32, 32)}
    run = lambda area: Evaluate(vec_masks=1, speck_area=area).run(  # noqa: E731
        {"final": target, "final.svg": svg}, {"image": target}, segmentation)
    assert run(5 * 256)["specks"] == 2   # the dot and the dash
    assert run(4 * 256)["specks"] == 1   # the dash only
    assert run(0)["specks"] == 0
    # The square and the dot lie in the object, the bar across its border: VeC 2 / 3; the
    # dot counted as a speck, 1 / 2.
    assert run(5 * 256)["vec"] == pytest.approx(2 / 3, abs=1e-4)
    assert run(5 * 256)["vec_without_specks"] == pytest.approx(1 / 2)
    assert run(0)["vec_without_specks"] == run(0)["vec"]
    # Half the paths are specks on this flat picture: the figures say so.
    assert "2 of the 4 paths are specks" in run(5 * 256)["specks_note"] and "specks_note" not in run(0)

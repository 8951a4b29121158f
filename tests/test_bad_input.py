"""Every bad input ends with status 2, one line on stderr naming the problem, cache intact."""
from __future__ import annotations

import struct
import zlib

import pytest
from PIL import Image

from conftest import FAST, blocks_image, cache_snapshot, run_cli


def _png_header_only(path, width, height):
    """A PNG whose IHDR declares width x height but that carries one tiny IDAT."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16)) + chunk(b"IEND", b""))


def _make(kind, tmp_path):
    path = tmp_path / f"{kind}.png"
    if kind == "missing":
        return [f"input={tmp_path / 'nope.png'}"], "does not exist"
    if kind == "directory":
        return [f"input={tmp_path}"], "directory"
    if kind == "text":
        path.write_text("this is not an image\n")
        return [f"input={path}"], "not a readable image"
    if kind == "truncated":
        Image.fromarray(blocks_image(64)).save(tmp_path / "full.png")
        data = (tmp_path / "full.png").read_bytes()
        path.write_bytes(data[: len(data) // 2])
        return [f"input={path}"], "truncated"
    if kind == "empty":
        path.write_bytes(b"")
        return [f"input={path}"], "empty"
    if kind == "tiny":
        Image.new("RGB", (1, 1), (255, 0, 0)).save(path)
        return [f"input={path}"], "1x1"
    if kind == "thin":  # readable, but a canvas of 32 px leaves it 1 px high
        Image.new("RGB", (400, 10), (255, 0, 0)).save(path)
        return [f"input={path}"], "canvas.size=300 or more"
    if kind == "huge_header":
        _png_header_only(path, 30000, 30000)
        return [f"input={path}"], "30000x30000"
    svg = tmp_path / f"{kind}.svg"
    if kind == "svg_not_xml":
        svg.write_text('<svg xmlns="http://www.w3.org/2000/svg"><rect width="5"')
        return [f"input={svg}"], "not a readable SVG"
    if kind == "svg_other_xml":
        svg.write_text("<html><body/></html>")
        return [f"input={svg}"], "not an SVG document"
    if kind == "svgz_not_gzip":
        packed = tmp_path / "bad.svgz"
        packed.write_text("<svg/>")
        return [f"input={packed}"], "not a readable .svgz"
    raise AssertionError(kind)


KINDS = ["missing", "directory", "text", "truncated", "empty", "tiny", "thin", "huge_header",
         "svg_not_xml", "svg_other_xml", "svgz_not_gzip"]


@pytest.fixture(scope="module")
def filled_cache(tmp_path_factory):
    """A cache holding one good run, for the bad runs to (not) damage."""
    root = tmp_path_factory.mktemp("filled")
    image = root / "good.png"
    Image.fromarray(blocks_image()).save(image)
    good = run_cli(f"input={image}", *FAST, f"hydra.run.dir={root / 'good'}", cache=root / "cache")
    assert good.returncode == 0, good.stderr
    return root / "cache"


@pytest.mark.parametrize("kind", KINDS)
def test_bad_image_exits_2_with_one_line(kind, tmp_path, filled_cache):
    before = cache_snapshot(filled_cache)
    overrides, needle = _make(kind, tmp_path)
    result = run_cli(*overrides, *FAST, f"hydra.run.dir={tmp_path / 'bad'}", cache=filled_cache)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert needle in lines[0]
    assert "Traceback" not in result.stderr
    assert cache_snapshot(filled_cache) == before


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["simplifier=wavelet"], "simplifier"),
        (["canvas.size=-5"], "canvas.size"),
        (["num_paths=0"], "num_paths"),
        (["simplifier.lambdas=[-1]"], "lambdas"),
        (["raster.filter_radius=0"], "filter_radius"),
        (["seed=-1"], "seed"),
        (["method=live", "method.optimize.seed=-3"], "visual.seed"),
        (["method=sglive", "method.optimize.segment_weight=2"], "visual.segment_weight"),
        (["method=sglive", "method.optimize.init_regions=edges"], "visual.init_regions"),
        (["visual.keep_best=maybe"], "visual.keep_best must be true or false"),
        (["color.mse_iterations_photo=-1"], "color.mse_iterations_photo"),
        (["export.transparent=sometimes"], "export.transparent"),
        (["visual.min_region_area_flat=-1"], "visual.min_region_area"),
        (["evaluation.metrics.speck_area=-1"], "evaluation.metrics.speck_area"),
        (["layer_masks.join_hidden=maybe"], "layer_masks.join_hidden must be true or false"),
    ],
)
def test_bad_option_exits_2(overrides, needle, tmp_path, cache_dir, image_file):
    result = run_cli(f"input={image_file}", *FAST, *overrides, f"hydra.run.dir={tmp_path / 'bad'}", cache=cache_dir)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert cache_snapshot(cache_dir) == {}

"""The command line: run folder contents, cached reruns, multirun sweeps."""
from __future__ import annotations

import json

import pytest
from PIL import Image

from conftest import FAST, run_cli


def test_run_writes_the_run_folder_and_reruns_from_cache(tmp_path, cache_dir, image_file):
    out = tmp_path / "run"
    args = (f"input={image_file}", *FAST, "canvas.size=40", "simplifier=bilateral", f"hydra.run.dir={out}")
    first = run_cli(*args, cache=cache_dir)
    assert first.returncode == 0, first.stderr
    lineage = json.loads((out / "lineage.json").read_text())
    assert {r["status"] for r in lineage.values()} == {"computed"}
    assert set(lineage) >= {"load", "simplify"}
    assert lineage["simplify"]["inputs"]["image"] == lineage["load"]["key"]
    levels = sorted((out / "levels").glob("level_*.png"))
    assert [p.name for p in levels] == [f"level_{i}.png" for i in range(5)]
    assert Image.open(levels[0]).size == (40, 40)
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["seconds"]) >= {"load", "simplify", "total"}
    assert "simplifier" in (out / "config.yaml").read_text()

    second = run_cli(*args, cache=cache_dir)
    assert second.returncode == 0, second.stderr
    again = json.loads((out / "lineage.json").read_text())
    assert {r["status"] for r in again.values()} == {"hit"}
    assert {k: r["key"] for k, r in again.items()} == {k: r["key"] for k, r in lineage.items()}


def test_same_pixels_under_another_name_hit_the_cache(tmp_path, cache_dir, image_file):
    copy = tmp_path / "copy.png"
    copy.write_bytes(image_file.read_bytes())
    run_cli(f"input={image_file}", *FAST, "simplifier=none", f"hydra.run.dir={tmp_path / 'a'}", cache=cache_dir)
    result = run_cli(f"input={copy}", *FAST, "simplifier=none", f"hydra.run.dir={tmp_path / 'b'}", cache=cache_dir)
    assert result.returncode == 0, result.stderr
    lineage = json.loads((tmp_path / "b" / "lineage.json").read_text())
    assert lineage["load"]["status"] == "hit"


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_multirun_over_simplifiers_shares_the_cache(launcher, tmp_path, cache_dir, image_file):
    sweep = tmp_path / "sweep"
    result = run_cli(
        "-m", f"hydra/launcher={launcher}", f"input={image_file}", *FAST,
        "simplifier=gaussian,bilateral,slic", f"hydra.sweep.dir={sweep}", cache=cache_dir,
    )
    assert result.returncode == 0, result.stderr
    jobs = sorted(p.parent for p in sweep.glob("*/lineage.json"))
    assert len(jobs) == 3
    loads = {json.loads((job / "lineage.json").read_text())["load"]["key"] for job in jobs}
    simplifies = {json.loads((job / "lineage.json").read_text())["simplify"]["key"] for job in jobs}
    assert len(loads) == 1 and len(simplifies) == 3
    # The shared load stage was computed once, whichever job got there first.
    statuses = [json.loads((job / "lineage.json").read_text())["load"]["status"] for job in jobs]
    assert statuses.count("computed") == 1

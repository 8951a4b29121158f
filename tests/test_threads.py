"""Thread policy: each process gets its share of the cores, and the result does not depend on it;
devices and canvases the machine cannot serve are refused in one line."""
from __future__ import annotations

import json

import pytest

from conftest import FAST, run_cli
from pipeline.threads import choose_threads


def test_auto_is_one_thread_and_an_explicit_count_wins(monkeypatch):
    import torch

    from pipeline.threads import apply_thread_policy

    assert choose_threads("auto") == 1
    assert choose_threads(3) == 3
    for bad in (0, -1, "many", True, 1.5):
        with pytest.raises(ValueError):
            choose_threads(bad)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    before = torch.get_num_threads()
    try:
        assert apply_thread_policy("auto") == 3 == torch.get_num_threads()  # the environment wins over auto ...
        assert apply_thread_policy(2) == 2 == torch.get_num_threads()       # ... an explicit setting over it
    finally:
        torch.set_num_threads(before)


def test_one_thread_or_two_give_the_same_svg(tmp_path, image_file):
    svgs = []
    for threads in (1, 2):
        out = tmp_path / f"t{threads}"
        result = run_cli(f"input={image_file}", *FAST, "num_paths=8", f"threads={threads}", f"hydra.run.dir={out}",
                         cache=tmp_path / f"cache{threads}", env={"OMP_NUM_THREADS": ""})
        assert result.returncode == 0, result.stderr
        svgs.append((out / "final.svg").read_text())
        assert json.loads((out / "metrics.json").read_text())["mse"] >= 0
    assert svgs[0] == svgs[1]


@pytest.mark.parametrize("option, message", [("threads=0", "threads"), ("device=cuda", "device"),
                                             ("device=tpu", "device"), ("canvas.size=4096", "canvas.size")])
def test_bad_threads_and_missing_devices_exit_2_with_one_line(tmp_path, image_file, option, message):
    import torch

    if option == "device=cuda" and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    result = run_cli(f"input={image_file}", *FAST, option, f"hydra.run.dir={tmp_path / 'run'}", cache=tmp_path / "cache")
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr

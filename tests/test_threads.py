"""Thread policy: each process gets its share of the cores, and the result does not depend on it;
devices and canvases the machine cannot serve are refused in one line."""
from __future__ import annotations

import json

import pytest

from conftest import FAST, run_cli
from pipeline.threads import busy_between, choose_threads, cpu_times


@pytest.mark.parametrize("cores, jobs, load, expected", [
    (2, 1, 0.0, 2), (2, 2, 0.0, 1), (2, 4, 0.0, 1), (16, 4, 0.0, 4), (16, 3, 0.0, 5),
    (2, 1, 1.0, 1),        # another run already keeps one core busy
    (8, 1, 20.0, 1),       # never below one
])
def test_auto_gives_each_job_its_share_of_the_cores(cores, jobs, load, expected):
    assert choose_threads("auto", cores, jobs, load) == expected


STAT = "cpu  {u} 0 {s} {i} {w} 0 0 {steal} 0 0\ncpu0 1 0 0 0 0 0 0 0 0 0\ncpu1 1 0 0 0 0 0 0 0 0 0\nintr 5\n"


def test_busy_cores_come_from_the_cpu_time_between_two_readings():
    before = cpu_times(STAT.format(u=100, s=50, i=1000, w=10, steal=7))
    assert before == (2, 150, 1010)
    # One of two CPUs busy (user and system time), the other idle; steal time counts for neither.
    after = cpu_times(STAT.format(u=130, s=70, i=1040, w=20, steal=500))
    assert busy_between(before, after) == pytest.approx(1.0)
    assert busy_between(before, before) == 0.0
    # What a loaded machine then gives a run: the cores left over.
    assert choose_threads("auto", 2, 1, busy_between(before, after)) == 1


def test_an_explicit_count_wins_and_nonsense_is_refused():
    assert choose_threads(3, cores=2) == 3
    for bad in (0, -1, "many", True, 1.5):
        with pytest.raises(ValueError):
            choose_threads(bad, cores=2)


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

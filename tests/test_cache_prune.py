"""Pruning the stage cache: least recently used entries go first, whole, and the rest stay intact."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

from conftest import REPO
from pipeline.cache import Cache


def filled(root, count=4, size=1000):
    """A cache of ``count`` entries ``k0``.. of about ``size`` bytes, last used 10, 9, ... days ago."""
    cache = Cache(root)
    now = time.time()
    for index in range(count):
        key = f"k{index}" + "0" * 62
        cache.publish(key, {"values": np.full(size // 8, index, np.float64)}, {"stage": "test"})
        used = now - (10 - index) * 86400
        os.utime(cache.entry_dir(key) / "manifest.json", (used, used))
    return cache


def keys(cache):
    return [key[:2] for key, _, _ in cache.entries()]


def test_prune_to_a_size_drops_the_least_recently_used_and_a_read_counts_as_use(tmp_path):
    cache = filled(tmp_path / "c")
    assert keys(cache) == ["k0", "k1", "k2", "k3"]
    assert cache.load(keys_full(cache)[1]) is not None  # k1 read now: the most recent
    assert keys(cache) == ["k0", "k2", "k3", "k1"]
    sizes = [size for _, size, _ in cache.entries()]
    expected = {"removed": 2, "freed": sizes[0] + sizes[1], "kept": 2, "kept_bytes": sizes[2] + sizes[3]}
    assert cache.prune(max_bytes=sizes[2] + sizes[3], dry_run=True) == expected
    assert keys(cache) == ["k0", "k2", "k3", "k1"]  # a dry run removes nothing
    counts = cache.prune(max_bytes=sizes[2] + sizes[3])
    assert counts["removed"] == 2 and keys(cache) == ["k3", "k1"]
    for key in keys_full(cache):  # what is kept reads back intact
        assert cache.manifest(key) is not None and cache.load(key)["values"].size == 1000 // 8


def test_prune_by_age_keeps_what_was_used_since(tmp_path):
    cache = filled(tmp_path / "c")
    leftover = tmp_path / "c" / "tmp" / "k9.crashed"
    leftover.mkdir()
    os.utime(leftover, (time.time() - 7200, time.time() - 7200))
    counts = cache.prune(unused_for=8.5 * 86400)  # k0 (10 days) and k1 (9 days) go
    assert counts["removed"] == 2 and keys(cache) == ["k2", "k3"]
    assert not leftover.exists()  # what a crashed writer left is cleared too
    assert cache.prune(unused_for=30 * 86400)["removed"] == 0


def test_cache_command_reports_prunes_and_refuses_bad_options(tmp_path):
    filled(tmp_path / "c")

    def command(*arguments):
        return subprocess.run([sys.executable, "-m", "layervec.cache_cli", "--root", str(tmp_path / "c"), *arguments],
                              cwd=REPO, capture_output=True, text=True, timeout=120)

    assert "4 entries" in command().stdout
    result = command("--unused-days", "9.5")
    assert result.returncode == 0 and "removed 1 entries" in result.stdout and "3 kept" in result.stdout
    for bad in (["--max-size", "lots"], ["--unused-days", "-1"]):
        result = command(*bad)
        assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    missing = subprocess.run([sys.executable, "-m", "layervec.cache_cli", "--root", str(tmp_path / "none")],
                             cwd=REPO, capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "not a layervec cache" in missing.stderr
    fresh = subprocess.run([sys.executable, "-m", "layervec.cache_cli"], cwd=REPO, capture_output=True, text=True,
                           timeout=120, env=dict(os.environ, LAYERVEC_CACHE_DIR=str(tmp_path / "unused")))
    assert fresh.returncode == 0 and "no cache yet" in fresh.stdout and not (tmp_path / "unused").exists()


def keys_full(cache):
    return [key for key, _, _ in cache.entries()]

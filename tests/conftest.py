"""Shared fixtures: tiny images on disk, an isolated cache, a way to run the CLI."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from layervec.app import execute, register_resolvers  # noqa: E402

register_resolvers()  # for the tests that compose the config with Hydra's own calls


def blocks_image(size: int = 48, seed: int = 0) -> np.ndarray:
    """An RGB uint8 test image: a few flat rectangles and a disc with a little noise."""
    rng = np.random.default_rng(seed)
    image = np.zeros((size, size, 3), np.float64)
    image[:] = (0.9, 0.85, 0.7)
    image[: size // 2, : size // 2] = (0.2, 0.4, 0.8)
    image[size // 2 :, size // 3 :] = (0.8, 0.2, 0.2)
    yy, xx = np.mgrid[:size, :size]
    image[(yy - size * 0.3) ** 2 + (xx - size * 0.7) ** 2 < (size * 0.18) ** 2] = (0.1, 0.7, 0.3)
    image += rng.normal(0, 0.05, image.shape)
    return (np.clip(image, 0, 1) * 255).astype(np.uint8)


# Overrides that keep a whole CLI run to about a second on a tiny canvas.
FAST = ("canvas.size=32", "structure.iterations=3", "visual.iterations=3", "visual.cleanup_iterations=2", "color.k=8")


@pytest.fixture
def image_file(tmp_path) -> Path:
    path = tmp_path / "blocks.png"
    Image.fromarray(blocks_image()).save(path)
    return path


@pytest.fixture
def cache_dir(tmp_path) -> Path:
    path = tmp_path / "cache"
    path.mkdir()
    return path


def run_cli(*overrides: str, cache: Path, cwd: Path = REPO, timeout: float = 300,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``python run.py`` with overrides and a private cache; return the finished process.
    ``env`` adds environment variables (an empty value removes one)."""
    extra = env or {}
    env = dict(os.environ, LAYERVEC_CACHE_DIR=str(cache))
    env.update({k: v for k, v in extra.items() if v})
    for key in [k for k, v in extra.items() if not v]:
        env.pop(key, None)
    return subprocess.run(
        [sys.executable, str(REPO / "run.py"), *overrides],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
    )


def cache_snapshot(root: Path) -> dict[str, float]:
    """Every file under ``root`` with its size and mtime, to prove a run left it alone."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


def compose_config(*overrides: str):
    """The app's config composed with ``overrides`` (in-process, no run folder)."""
    from layervec.api import compose

    return compose(overrides)


def run_pipeline(run_dir: Path, cache: Path, *overrides: str) -> dict:
    """Run the whole method in-process; return the metrics, lineage in ``run_dir``."""
    cfg = compose_config(f"cache_dir={cache}", *overrides)
    return execute(cfg, run_dir)

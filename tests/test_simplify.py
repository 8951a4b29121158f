"""Simplifiers: level count, shape, dtype, and levels that get simpler."""
from __future__ import annotations

import numpy as np
import pytest
from hydra.utils import instantiate

from conftest import blocks_image
from layervec.api import compose
from stages.images import total_variation
from stages.simplify import mean_colour_fill

OPTIONS = ["gaussian", "bilateral", "slic", "l0", "none"]


def make(option):
    cfg = compose([f"simplifier={option}"])
    return instantiate(cfg.simplifier, _convert_="all")


@pytest.fixture(scope="module")
def image():
    # 128 px: the paper's lengths are for 512 px and shrink with the canvas.
    return (blocks_image(128, seed=3) / 255.0).astype(np.float32)


@pytest.mark.parametrize("option", OPTIONS)
def test_levels_shape_dtype_and_simplicity(option, image):
    original = image.copy()
    levels = make(option).run(image={"image": image})["levels"]
    assert levels.shape == ((1 if option == "none" else 5),) + image.shape
    assert levels.dtype == image.dtype
    np.testing.assert_array_equal(levels[0], original)
    np.testing.assert_array_equal(image, original)  # the input is not modified
    assert levels.min() >= 0.0 and levels.max() <= 1.0
    variation = [total_variation(level) for level in levels]
    assert all(b <= a * (1 + 1e-6) for a, b in zip(variation, variation[1:])), variation
    if option != "none":
        assert variation[-1] < 0.9 * variation[0], variation


def test_mean_colour_fill_gives_region_means():
    image = np.zeros((2, 4, 3), np.float32)
    image[:, :2] = 0.2
    image[0, 2:] = 0.4
    image[1, 2:] = 0.8
    labels = np.array([[0, 0, 1, 1], [0, 0, 1, 1]])
    filled = mean_colour_fill(image, labels)
    np.testing.assert_allclose(filled[:, 2:], 0.6, atol=1e-6)
    np.testing.assert_allclose(filled[:, :2], 0.2, atol=1e-6)


def test_lengths_scale_with_canvas():
    # The same content at twice the size is blurred by twice the pixels.
    small = (blocks_image(64, seed=1) / 255.0).astype(np.float32)
    import cv2
    big = cv2.resize(small, (128, 128), interpolation=cv2.INTER_NEAREST)
    simplifier = make("gaussian")
    small_last = simplifier.run(image={"image": small})["levels"][-1]
    big_last = simplifier.run(image={"image": big})["levels"][-1]
    down = cv2.resize(big_last, (64, 64), interpolation=cv2.INTER_AREA)
    assert np.abs(down - small_last).mean() < 0.02


def test_l0_levels_do_not_wrap_around_the_borders():
    # A dark shape touching the bottom edge of a white canvas: a periodic solver pulls the
    # top rows towards it (the top row fell to 0.76 at lambda 0.04 before the borders were
    # mirrored); the top rows must stay white.
    image = np.ones((64, 64, 3), np.float32)
    image[44:, 20:44] = 0.05
    levels = make("l0").run(image={"image": image})["levels"]
    for level in levels[1:]:
        assert level[:8].min() > 0.97, level[:8].min()
        assert level[-4:, 24:40].max() < 0.4  # the shape itself is kept

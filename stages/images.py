"""Image helpers shared by the stages (float RGB in [0, 1] throughout)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

REFERENCE_SIZE = 512  # the paper's canvas; lengths in config are given for it


def length_scale(image: np.ndarray) -> float:
    """Factor that turns a length given for a 512 px canvas into this image's pixels."""
    return max(image.shape[:2]) / REFERENCE_SIZE


def save_png(image: np.ndarray, path: Path) -> None:
    """Write a float RGB(A) image in [0, 1] as an 8-bit PNG, creating folders."""
    path.parent.mkdir(parents=True, exist_ok=True)
    array = np.clip(np.asarray(image, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    Image.fromarray(array).save(path)


def total_variation(image: np.ndarray) -> float:
    """Mean absolute difference between neighbouring pixels (all channels)."""
    image = np.asarray(image, dtype=np.float64)
    return float(np.abs(np.diff(image, axis=0)).mean() + np.abs(np.diff(image, axis=1)).mean())

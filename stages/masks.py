"""Binary masks shared by the stages: compact storage, clean-up, fast overlaps.

Masks are boolean (M, H, W) stacks. In artifacts they are bit-packed along the width
(``pack`` / ``unpack``) so a few thousand masks stay a few MB.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


def pack(masks: np.ndarray) -> np.ndarray:
    return np.packbits(np.asarray(masks, dtype=bool), axis=-1)


def unpack(packed: np.ndarray, width: int) -> np.ndarray:
    return np.unpackbits(packed, axis=-1, count=width).astype(bool)


def pieces_of_labels(labels: np.ndarray, min_area: float) -> list[np.ndarray]:
    """A label image (labels < 0 ignored) -> cleaned masks, largest first.

    Every label becomes its 8-connected pieces of >= ``min_area`` pixels with their holes
    filled. A hole is a region outside the piece that does not reach the canvas border,
    so a piece touching a corner is filled correctly (no flood fill from a fixed seed);
    the work happens inside each label's bounding box, where "reaches the border of the
    box" means the same thing.
    """
    height, width = labels.shape
    shifted = np.where(labels >= 0, labels + 1, 0)
    pieces = []
    eight = np.ones((3, 3), bool)
    for value, box in enumerate(ndimage.find_objects(shifted), start=1):
        if box is None:
            continue
        region = shifted[box] == value
        if np.count_nonzero(region) < min_area:
            continue
        parts, count = ndimage.label(region, structure=eight)
        areas = np.bincount(parts.ravel(), minlength=count + 1)
        for index in np.nonzero(areas[1:] >= min_area)[0] + 1:
            mask = np.zeros((height, width), bool)
            mask[box] = ndimage.binary_fill_holes(parts == index)
            pieces.append(mask)
    pieces.sort(key=lambda piece: -int(np.count_nonzero(piece)))
    return pieces


def clean(mask: np.ndarray, min_area: float) -> list[np.ndarray]:
    """One mask -> its cleaned pieces (see ``pieces_of_labels``), largest first."""
    return pieces_of_labels(np.where(mask, 0, -1), min_area)


@dataclass
class BoxedMask:
    """A mask kept as its bounding box crop, for cheap intersections."""

    y0: int
    x0: int
    crop: np.ndarray  # bool (h, w)
    area: int

    @classmethod
    def of(cls, mask: np.ndarray) -> "BoxedMask":
        rows = np.flatnonzero(mask.any(1))
        cols = np.flatnonzero(mask.any(0))
        if rows.size == 0:
            return cls(0, 0, np.zeros((0, 0), bool), 0)
        crop = mask[rows[0]: rows[-1] + 1, cols[0]: cols[-1] + 1]
        return cls(int(rows[0]), int(cols[0]), crop, int(crop.sum()))

    def intersection(self, other: "BoxedMask") -> int:
        y0, x0 = max(self.y0, other.y0), max(self.x0, other.x0)
        y1 = min(self.y0 + self.crop.shape[0], other.y0 + other.crop.shape[0])
        x1 = min(self.x0 + self.crop.shape[1], other.x0 + other.crop.shape[1])
        if y1 <= y0 or x1 <= x0:
            return 0
        a = self.crop[y0 - self.y0: y1 - self.y0, x0 - self.x0: x1 - self.x0]
        b = other.crop[y0 - other.y0: y1 - other.y0, x0 - other.x0: x1 - other.x0]
        return int(np.count_nonzero(a & b))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 1.0

"""Step 1: progressive simplification -> the simplified image sequence.

Every simplifier takes the loaded ``image`` and returns ``levels``, float32
(L, H, W, 3) in [0, 1]: ``levels[0]`` is the input itself, the last the simplest.
Lengths in the parameters are given for a 512 px canvas and scaled to the image.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pipeline import Stage, UserError
from stages.images import length_scale, save_png, total_variation


class Simplifier(Stage):
    LIBRARIES = ("numpy", "opencv-contrib-python-headless", "scikit-image")

    def simplify(self, image: np.ndarray) -> list[np.ndarray]:
        """Return the simplified levels L1.. for ``image`` (float32 RGB in [0, 1])."""
        raise NotImplementedError

    def run(self, image: dict) -> dict:
        source = image["image"]
        levels = [source] + [np.clip(level, 0.0, 1.0).astype(source.dtype) for level in self.simplify(source)]
        return {"levels": np.stack(levels)}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        for index, level in enumerate(artifact["levels"]):
            save_png(level, run_dir / "levels" / f"level_{index}.png")
        return {"num_levels": len(artifact["levels"]),
                "level_total_variation": [round(total_variation(level), 6) for level in artifact["levels"]]}


def _positive_list(name: str, values, kind=float) -> list:
    values = list(values)
    if not values or any(not isinstance(v, (int, float)) or v <= 0 for v in values):
        raise UserError(f"{name} must be a non-empty list of positive numbers, got {values!r}")
    return [kind(v) for v in values]


class NoSimplifier(Simplifier):
    """The ablation 'without the sequence': only L0."""

    VERSION = 1

    def simplify(self, image):
        return []


class GaussianSimplifier(Simplifier):
    """Gaussian blur with growing kernels (the paper's ablation).

    ``kernel_sizes`` are in pixels at 512 px; each becomes the standard deviation that
    OpenCV pairs with a kernel of that size, 0.3 * ((k - 1) / 2 - 1) + 0.8, scaled to the
    canvas (an even size such as 2 has no centred kernel, its sigma is still defined).
    """

    VERSION = 1

    def __init__(self, kernel_sizes=(2, 6, 10, 14)):
        self.kernel_sizes = _positive_list("simplifier.kernel_sizes", kernel_sizes)

    def simplify(self, image):
        scale = length_scale(image)
        sigmas = [(0.3 * ((k - 1) * 0.5 - 1) + 0.8) * scale for k in self.kernel_sizes]
        return [cv2.GaussianBlur(image, (0, 0), sigmaX=s, sigmaY=s, borderType=cv2.BORDER_REFLECT) for s in sigmas]


class BilateralSimplifier(Simplifier):
    """Bilateral filtering with growing (diameter, sigma_color, sigma_space).

    ``diameters`` and ``sigma_space`` in pixels at 512 px; ``sigma_color`` in 8-bit units.
    """

    VERSION = 1

    def __init__(self, diameters=(10, 15, 20, 25), sigma_color=(100, 150, 200, 250), sigma_space=(100, 150, 200, 250)):
        self.diameters = _positive_list("simplifier.diameters", diameters)
        self.sigma_color = _positive_list("simplifier.sigma_color", sigma_color)
        self.sigma_space = _positive_list("simplifier.sigma_space", sigma_space)
        if not len(self.diameters) == len(self.sigma_color) == len(self.sigma_space):
            raise UserError("simplifier.diameters, sigma_color and sigma_space must have the same length")

    def simplify(self, image):
        scale = length_scale(image)
        return [
            cv2.bilateralFilter(image, max(1, round(d * scale)), sc / 255.0, ss * scale)
            for d, sc, ss in zip(self.diameters, self.sigma_color, self.sigma_space)
        ]


class SlicSimplifier(Simplifier):
    """SLIC superpixels, each filled with its mean colour; fewer superpixels per level."""

    VERSION = 1

    def __init__(self, num_segments=(400, 200, 100, 50), compactness: float = 10.0):
        self.num_segments = _positive_list("simplifier.num_segments", num_segments, int)
        self.compactness = float(compactness)

    def simplify(self, image):
        from skimage.segmentation import slic  # here: it loads scipy.cluster, a quarter second

        levels = []
        for count in self.num_segments:
            labels = slic(image, n_segments=count, compactness=self.compactness, start_label=0, channel_axis=-1)
            levels.append(mean_colour_fill(image, labels))
        return levels


class L0Simplifier(Simplifier):
    """L0 gradient minimisation (Xu et al. 2011): flat regions, sharp boundaries.

    ``lambdas`` weight the count of non-zero gradients (larger = flatter); ``kappa`` is
    the solver's continuation rate.
    """

    VERSION = 2  # 2: mirrored borders (1 wrapped around: a shape at one edge bled into the opposite one)

    def __init__(self, lambdas=(0.005, 0.01, 0.02, 0.04), kappa: float = 2.0):
        self.lambdas = _positive_list("simplifier.lambdas", lambdas)
        if kappa <= 1:
            raise UserError(f"simplifier.kappa must be > 1, got {kappa!r}")
        self.kappa = float(kappa)

    def simplify(self, image):
        # l0Smooth solves in the Fourier domain, so it treats the image as periodic: the
        # bottom rows are the top rows' neighbours. Smoothing the image mirrored into a
        # 2H x 2W tile makes every border meet its own reflection (the period of the tile),
        # so nothing crosses from one edge to the other; the top-left quarter is the result.
        height, width = image.shape[:2]
        tile = np.concatenate([image, image[::-1]], axis=0)
        tile = np.ascontiguousarray(np.concatenate([tile, tile[:, ::-1]], axis=1))
        # l0Smooth writes into its source buffer, so each call gets its own copy.
        return [cv2.ximgproc.l0Smooth(tile.copy(), None, lam, self.kappa)[:height, :width] for lam in self.lambdas]


class RegionSimplifier(Simplifier):
    """A region scale-space: level 1 is a fine Felzenszwalb partition of the input (``scale``,
    ``min_size``: areas in px at 512), each region painted with the input's mean colour
    under it. Every next level takes the previous level's regions, gives away each region
    thinner than ``radii[k]`` (px at 512) or smaller than ``areas[k]`` (px at 512) to its
    neighbours (``stages.segment.absorb_regions``), then merges neighbours whose mean
    colours lie within ``colour_distance[k]`` (RGB distance, [0, 1]) on their adjacency
    graph. So levels nest: an eye goes into its face, a vein into its wing, and the coarse
    levels hold whole objects, as the paper's SDS levels do. ``radii``, ``areas`` and
    ``colour_distance`` list the levels after the first (L2, L3, L4 by default).
    """

    VERSION = 1
    LIBRARIES = Simplifier.LIBRARIES + ("scipy",)

    def __init__(self, scale: float = 300.0, sigma: float = 0.8, min_size: float = 30.0,
                 radii=(3.0, 6.0, 12.0), areas=(200.0, 1000.0, 4000.0), colour_distance=(0.06, 0.1, 0.16)):
        if scale <= 0 or sigma < 0 or min_size < 0:
            raise UserError("simplifier.scale must be > 0, sigma and min_size >= 0")
        self.radii = [float(v) for v in radii]
        self.areas = [float(v) for v in areas]
        self.colour_distance = [float(v) for v in colour_distance]
        if not self.radii or not len(self.radii) == len(self.areas) == len(self.colour_distance) \
                or min(self.radii + self.areas + self.colour_distance) < 0:
            raise UserError("simplifier.radii, areas and colour_distance must be lists of the same length, "
                            "with values >= 0")
        self.scale, self.sigma, self.min_size = float(scale), float(sigma), float(min_size)

    def partitions(self, image: np.ndarray) -> list[np.ndarray]:
        """The label images (H, W) of levels 1.. , each a coarsening of the one before."""
        from skimage.segmentation import felzenszwalb

        from stages.segment import absorb_regions, merge_regions

        factor = length_scale(image)
        labels = felzenszwalb(image, scale=self.scale * factor ** 2, sigma=self.sigma * factor,
                              min_size=max(1, int(round(self.min_size * factor ** 2))), channel_axis=-1)
        result = [labels]
        for radius, area, distance in zip(self.radii, self.areas, self.colour_distance):
            labels = absorb_regions(labels, radius * factor, area * factor ** 2, image)
            labels = merge_regions(labels, image, [distance])[0]
            result.append(labels)
        return result

    def simplify(self, image):
        return [mean_colour_fill(image, labels) for labels in self.partitions(image)]


def mean_colour_fill(image: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Replace every labelled region of ``image`` by its mean colour."""
    flat = labels.reshape(-1)
    counts = np.bincount(flat)
    means = np.stack([np.bincount(flat, weights=image[..., c].reshape(-1)) for c in range(image.shape[2])], axis=1)
    means /= np.maximum(counts, 1)[:, None]
    return means[labels].astype(image.dtype)

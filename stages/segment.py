"""Step 2: segment every level of the simplified sequence into masks.

Output artifact: ``masks`` (bit-packed bool (M, H, W), see ``stages.masks``), ``mask_level``
(M,) the level each mask came from, ``canvas`` [W, H]. Masks are cleaned (holes filled,
one mask per connected piece, tiny pieces dropped) and ordered most simplified level
first, largest first within a level. The full-canvas background mask is added by the
layering stage. Lengths and areas are given for a 512 px canvas and scaled.
"""
from __future__ import annotations

import hashlib
import heapq
import logging
from pathlib import Path

import numpy as np
from skimage.segmentation import felzenszwalb

from pipeline import Stage, UserError
from stages.images import length_scale
from stages.masks import pack, pieces_of_labels, unpack

log = logging.getLogger(__name__)


class Segmenter(Stage):
    LIBRARIES = ("numpy", "scipy", "scikit-image")

    def __init__(self, min_area: float = 100.0):
        if min_area < 0:
            raise UserError(f"segmenter.min_area must be >= 0, got {min_area!r}")
        self.min_area = float(min_area)

    def segment(self, image: np.ndarray) -> list[np.ndarray]:
        """Label images (int (H, W), one per granularity) of one level, float RGB in [0, 1]."""
        raise NotImplementedError

    def run(self, levels: dict | None = None, image: dict | None = None) -> dict:
        """Segment every level of ``levels`` (or the single ``image``, for evaluation)."""
        stack = levels["levels"] if levels is not None else image["image"][None]
        height, width = stack.shape[1:3]
        min_area = self.min_area * length_scale(stack[0]) ** 2
        masks, origin = [], []
        for index in range(len(stack) - 1, -1, -1):  # most simplified first
            pieces = [piece for labels in self.segment(stack[index]) for piece in pieces_of_labels(labels, min_area)]
            masks += pieces
            origin += [index] * len(pieces)
        if not masks:
            log.warning("the segmenter found no mask of %.0f px or more; only the background is left", min_area)
        array = np.stack(masks) if masks else np.zeros((0, height, width), bool)
        return {"masks": pack(array), "mask_level": np.array(origin, np.int64), "canvas": [width, height]}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        return {"num_masks": int(len(artifact["mask_level"]))}


class FelzenszwalbSegmenter(Segmenter):
    """Felzenszwalb-Huttenlocher graph segmentation of each level.

    ``scale`` (larger = larger regions) and ``min_size`` are areas in pixels at 512 px,
    ``sigma`` the pre-smoothing in pixels at 512 px; all follow the canvas. ``scale`` may be
    a list: one partition per scale, so that the masks nest at several granularities (as
    SAM's whole / part / subpart masks do); ``min_size`` is then one area or one per scale.
    """

    VERSION = 1

    def __init__(self, scale=300.0, sigma: float = 0.8, min_size=100.0, min_area: float = 100.0):
        super().__init__(min_area)
        scales = [float(v) for v in (scale if isinstance(scale, (list, tuple)) else [scale])]
        sizes = [float(v) for v in (min_size if isinstance(min_size, (list, tuple)) else [min_size] * len(scales))]
        if not scales or len(sizes) != len(scales) or min(scales) <= 0 or sigma < 0 or min(sizes) < 0:
            raise UserError("segmenter.scale must be > 0 (or a list of them), sigma >= 0, and min_size >= 0 "
                            "(one value, or one per scale)")
        self.scales, self.sigma, self.min_sizes = scales, float(sigma), sizes

    def segment(self, image):
        factor = length_scale(image)
        return [felzenszwalb(image, scale=scale * factor ** 2, sigma=self.sigma * factor,
                             min_size=max(1, int(round(size * factor ** 2))), channel_axis=-1)
                for scale, size in zip(self.scales, self.min_sizes)]


class HierarchicalSegmenter(Segmenter):
    """SLIC superpixels merged greedily on their region adjacency graph.

    Adjacent regions whose mean colours are closest merge first (means are updated after
    every merge); the regions present when the merge distance first exceeds each of
    ``thresholds`` (RGB distance, colours in [0, 1]) are all kept, so every level gives
    masks at several granularities, nested like a hierarchy. ``num_segments`` superpixels
    per level whatever the canvas (their size follows it).
    """

    VERSION = 1

    def __init__(self, num_segments: int = 400, compactness: float = 10.0, thresholds=(0.06, 0.12, 0.24),
                 min_area: float = 100.0):
        super().__init__(min_area)
        thresholds = sorted(float(t) for t in thresholds)
        if not thresholds or thresholds[0] <= 0 or num_segments < 1:
            raise UserError("segmenter.thresholds must be positive numbers and num_segments >= 1")
        self.num_segments, self.compactness, self.thresholds = int(num_segments), float(compactness), thresholds

    def segment(self, image):
        from skimage.segmentation import slic  # here: it loads scipy.cluster, a quarter second

        superpixels = slic(image, n_segments=self.num_segments, compactness=self.compactness, start_label=0,
                           channel_axis=-1)
        return merge_regions(superpixels, image, self.thresholds)


def region_graph(labels: np.ndarray, image: np.ndarray):
    """The region adjacency graph of ``labels`` (int (H, W), values 0..n-1) over ``image``:
    (pixel counts (n,), colour sums (n, C), neighbour sets per region, the adjacent pairs (m, 2))."""
    count = int(labels.max()) + 1
    sizes = np.bincount(labels.ravel(), minlength=count).astype(np.float64)
    sums = np.stack([np.bincount(labels.ravel(), weights=image[..., c].ravel(), minlength=count)
                     for c in range(image.shape[2])], axis=1)
    pairs = np.concatenate([
        np.stack([labels[:, :-1].ravel(), labels[:, 1:].ravel()], 1),
        np.stack([labels[:-1, :].ravel(), labels[1:, :].ravel()], 1),
    ])
    pairs = np.unique(np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1), axis=0)
    neighbours: list[set[int]] = [set() for _ in range(count)]
    for a, b in pairs.tolist():
        neighbours[a].add(b)
        neighbours[b].add(a)
    return sizes, sums, neighbours, pairs


def roots(parent: np.ndarray) -> np.ndarray:
    """Each entry's root in a union-find ``parent`` table (path compression over the whole table)."""
    parent = parent.copy()
    while True:
        following = parent[parent]
        if np.array_equal(following, parent):
            return parent
        parent = following


def merge_regions(labels: np.ndarray, image: np.ndarray, thresholds: list[float]) -> list[np.ndarray]:
    """Greedy merging of adjacent regions by mean colour distance.

    Returns one label image per threshold (ascending): the partition reached just before
    the first merge whose distance exceeds that threshold.
    """
    labels = np.unique(labels, return_inverse=True)[1].reshape(labels.shape)
    count = int(labels.max()) + 1
    sizes, sums, neighbours, pairs = region_graph(labels, image)
    parent = np.arange(count)
    version = [0] * count
    alive = [True] * count

    def distance(a: int, b: int) -> float:
        return float(np.linalg.norm(sums[a] / sizes[a] - sums[b] / sizes[b]))

    heap = [(distance(a, b), a, b, 0, 0) for a, b in pairs.tolist()]
    heapq.heapify(heap)
    results = []

    def snapshot():
        results.append(roots(parent)[labels])

    pending = list(thresholds)
    while heap and pending:
        d, a, b, va, vb = heapq.heappop(heap)
        if not (alive[a] and alive[b]) or version[a] != va or version[b] != vb:
            continue
        while pending and d > pending[0]:
            snapshot()
            pending.pop(0)
        if not pending:
            break
        keep, gone = (a, b) if sizes[a] >= sizes[b] else (b, a)
        sums[keep] += sums[gone]
        sizes[keep] += sizes[gone]
        parent[gone] = keep
        alive[gone] = False
        version[keep] += 1
        neighbours[keep] |= neighbours[gone]
        neighbours[keep] -= {keep, gone}
        for n in neighbours[gone]:
            if n != keep:
                neighbours[n].discard(gone)
                neighbours[n].add(keep)
        neighbours[gone] = set()
        for n in neighbours[keep]:
            heapq.heappush(heap, (distance(keep, n), keep, n, version[keep], version[n]))
    while pending:
        snapshot()
        pending.pop(0)
    return results


def absorb_regions(labels: np.ndarray, min_radius: float, min_area: float, image: np.ndarray | None = None) -> np.ndarray:
    """The label image with every region thinner than ``min_radius`` px (the radius of the
    largest disc inside it) or smaller than ``min_area`` px given to its neighbours. A thin
    region's pixels each take the label of the nearest pixel of a region that stays: a vein
    across a wing goes, and the wing's two sides touch. A small one, with ``image`` ((H, W, 3)
    in [0, 1]), goes whole to the neighbour whose mean colour is nearest, smallest first, and
    stays once what it gathered reaches ``min_area``: the teeth and gaps of a mouth, each too
    small, make one mouth, where nearest pixels would share them out to the face around; an
    eye, with no neighbour but its face, goes into the face. Without ``image`` small regions
    go by nearest pixel too. The largest region always stays."""
    from scipy import ndimage

    labels = np.unique(labels, return_inverse=True)[1].reshape(labels.shape)
    count = int(labels.max()) + 1
    areas = np.bincount(labels.ravel(), minlength=count)
    edge = np.zeros(labels.shape, bool)  # pixels with a 4-neighbour of another region
    edge[:-1] |= labels[:-1] != labels[1:]
    edge[1:] |= labels[1:] != labels[:-1]
    edge[:, :-1] |= labels[:, :-1] != labels[:, 1:]
    edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    depth = ndimage.distance_transform_edt(~edge) + 0.5  # an edge pixel is half a pixel deep
    radius = np.asarray(ndimage.maximum(depth, labels, np.arange(count)), dtype=np.float64)
    thin = radius < min_radius
    small = (areas < min_area) & ~thin
    largest = int(np.argmax(areas))
    thin[largest] = small[largest] = False
    if image is None:
        thin, small = thin | small, np.zeros_like(small)
    if thin.any():
        removed = thin[labels]
        nearest = ndimage.distance_transform_edt(removed, return_distances=False, return_indices=True)
        labels = labels[nearest[0], nearest[1]]
    if small.any():
        labels = _merge_small(labels, image, np.flatnonzero(small), min_area)
    return labels


def _merge_small(labels: np.ndarray, image: np.ndarray, small: np.ndarray, min_area: float) -> np.ndarray:
    """``labels`` with each region of ``small`` (smallest first) merged whole into the
    neighbour of nearest mean colour, unless merges into it already made it ``min_area``."""
    areas, sums, neighbours, _ = region_graph(labels, image)
    parent = np.arange(len(areas))
    for region in sorted((int(r) for r in small if areas[r] > 0), key=lambda r: areas[r]):
        if parent[region] != region or areas[region] >= min_area or not neighbours[region]:
            continue
        colour = sums[region] / areas[region]
        into = min(neighbours[region], key=lambda n: (float(np.linalg.norm(sums[n] / areas[n] - colour)), n))
        parent[region] = into
        areas[into] += areas[region]
        sums[into] += sums[region]
        for n in neighbours[region]:
            neighbours[n].discard(region)
            if n != into:
                neighbours[n].add(into)
                neighbours[into].add(n)
        neighbours[into].discard(into)
        neighbours[region] = set()
    return roots(parent)[labels]


def colour_codes(image: np.ndarray) -> np.ndarray:
    """The 24-bit code (int (H, W)) of each pixel's colour of ``image`` (RGB in [0, 1]) in
    8-bit steps: equal codes, equal colours."""
    codes = np.round(np.asarray(image, np.float64) * 255).astype(np.int64)
    return (codes[..., 0] * 256 + codes[..., 1]) * 256 + codes[..., 2]


def colour_labels(image: np.ndarray) -> np.ndarray:
    """One label (int (H, W), 0..n-1) per colour of ``image`` (RGB in [0, 1]) in 8-bit steps."""
    codes = colour_codes(image)
    return np.unique(codes, return_inverse=True)[1].reshape(codes.shape)


_FLAT: dict[tuple, bool] = {}  # is_flat's answers by the image's digest


def is_flat(image: np.ndarray, min_area: float = 100.0, share: float = 0.5, labels: np.ndarray | None = None) -> bool:
    """Whether ``image`` is flat artwork: its pieces of one exact colour of ``min_area`` px
    (at 512) or more cover ``share`` of it. A photo, or a blurred level, is not.

    The answer is kept by the image's content: the segmenter, the layering and the colour
    fit all ask it of the input."""
    image = np.ascontiguousarray(image)
    key = (hashlib.sha1(image.view(np.uint8)).hexdigest(), image.shape, image.dtype.str, float(min_area), float(share))
    if key not in _FLAT:
        labels = colour_labels(image) if labels is None else labels
        least = max(min_area * length_scale(image) ** 2, 1)
        # A colour with fewer pixels than a piece needs has no piece: left out before the
        # pieces are looked for, a photo's hundred thousand colours cost one count, not a
        # pass each (6.5 s -> a fraction of a second at 1024 px), with the same pieces.
        common = np.bincount(labels.ravel()) >= least
        labels = np.where(common[labels], labels, -1)
        flat = sum(int(piece.sum()) for piece in pieces_of_labels(labels, least))
        if len(_FLAT) >= 64:
            _FLAT.clear()
        # pieces_of_labels fills holes, so a region around others counts them too: bound it.
        _FLAT[key] = min(flat, labels.size) >= share * labels.size
    return _FLAT[key]


def flat_or(image: np.ndarray, value, flat_value):
    """``flat_value`` where it is given (not None) and ``image`` is flat artwork
    (``is_flat``), else ``value``: how the stages' ``*_flat`` settings take effect."""
    return flat_value if flat_value is not None and is_flat(image) else value


class FlatSegmenter(Segmenter):
    """Regions of one flat colour: every 8-connected piece of pixels of exactly the same
    colour (in 8-bit steps) is a mask. Made for levels painted region by region
    (``simplifier=regions``) and for flat artwork, where a region and its colour are the
    same thing. A level that is not flat (its pieces of ``min_area`` or more cover less
    than ``flat_share`` of it: a photo, or a blurred level) is segmented by Felzenszwalb
    with ``scale``, ``sigma``, ``min_size`` instead (``FelzenszwalbSegmenter``).
    ``min_radius`` (px at 512): pieces thinner than this go to the pieces beside them
    (``absorb_regions``), mostly the strips of anti-aliased colour along the edges of flat
    artwork: as masks of their own, each would take a structure path 1 px wide from the
    budget; dropped, they would leave gaps between the shapes."""

    VERSION = 1

    def __init__(self, min_area: float = 100.0, flat_share: float = 0.5, scale: float = 1000.0, sigma: float = 0.8,
                 min_size: float = 400.0, min_radius: float = 0.0):
        super().__init__(min_area)
        if min_radius < 0:
            raise UserError(f"segmenter.min_radius must be >= 0, got {min_radius!r}")
        self.min_radius = float(min_radius)
        if not 0 <= flat_share <= 1:
            raise UserError(f"segmenter.flat_share must be in [0, 1], got {flat_share!r}")
        self.flat_share = float(flat_share)
        self.fallback = FelzenszwalbSegmenter(scale, sigma, min_size, min_area)

    def segment(self, image):
        labels = colour_labels(image)
        if not is_flat(image, self.min_area, self.flat_share, labels):
            return self.fallback.segment(image)
        if self.min_radius:
            from skimage.measure import label

            pieces = label(labels + 1, background=0, connectivity=2)  # a colour's pieces, one by one
            labels = absorb_regions(pieces, self.min_radius * length_scale(image), 0.0)
        return [labels]


def load_masks(artifact: dict) -> np.ndarray:
    """The boolean (M, H, W) masks of a segment or layer_masks artifact."""
    width, height = artifact["canvas"]
    masks = unpack(artifact["masks"], width)
    return masks.reshape(-1, height, width)

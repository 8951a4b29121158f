"""Step 7, Stage II: visual refinement toward ``num_paths`` paths in all.

``rounds`` rounds; each but the last adds ``add_fraction`` of the paths still missing, or
of the error regions there are when they are fewer (not in the paper: a round then leaves
the same share of them to the next, whatever the budget, so that a budget larger than the
image needs gives the same SVG, never a worse one); the last adds all that are missing. New
paths start at the largest regions of the error between the current render and the k-means
quantised input: per-pixel squared error (summed over channels), zero below
``error_threshold``, binned by quantiles into ``bins`` bins; the 4-connected components of
every bin are ranked by pixel count. Each region is traced like a structure mask (holes
slit open) and takes its mean input colour. A region covering at least ``insert_cover`` of
a structure path while being more than ``insert_area_ratio`` times its area goes just
behind that path, in its layer; the others go into the visual layer in front.

With ``schedule`` (a list of block sizes, the last repeated) the rounds add those blocks
instead, until ``num_paths`` (LIVE's schedule); ``cleanup: false`` skips the clean-up;
``init_shape: circle`` starts each new path as a circle (LIVE) instead of the region's
traced outline: of radius ``init_radius`` (px at 512; LIVE's release starts every path at
a fixed small radius) or, when it is null, of the region's area. ``random_positions``
(LIVE's release): the paths for which no error region is left start as circles of
``init_radius`` (10 px at 512 when null) at uniformly random points (seeded by ``seed``),
so that a round always adds what it asks for. LIVE's two losses are options:
``udf_distance`` (px at 512) weights the squared error by LIVE's UDF, 1 on the boundary of
the paths added in the round, falling to 0 at that distance, with the weights of earlier
rounds kept; ``xing_weight`` adds LIVE's self-crossing (Xing) loss of those paths.
SGLIVE's two changes are options too: ``init_regions: segments`` places the new paths at
the segments of most error of a gradient-aware segmentation of the error
(``error_segments``) instead of at the quantile bins' regions, and when none is left draws
the random points where the render is brighter than the input; ``segment_weight`` makes the
error inside the new paths, where they lie on the segments they were placed at, count at
least that much (earlier blocks' such pixels kept), the rest of the UDF weight losing that
share.
``clear_weight`` (not in the paper) adds, on a transparent input (``stages.load``'s
``alpha``), that weight times the mean over the canvas of the square of how much of each
fully clear pixel the visual paths hide (``vector.raster.cover``; theirs alone, cheap to
composite each step, as the frozen paths cannot move). Over white, the colour the input is
composited over, a white path spilling onto clear pixels costs nothing; placed on a
coloured page, the SVG shows it. Elsewhere the colour error places the edges (the input's
alpha itself as the target cost fidelity over white: on 12 clipart drawings MSE +19 %).
``contain_weight`` (not in the paper) adds the mean share of each visual path lying outside
its segment, the smallest of the input's segments (the ``masks`` input, level 0) that share
the most pixels with the path when it is first optimised: paths then stay inside the
objects they were placed on, at some cost in fidelity.

Only visual paths are optimised (points and RGBA, Adam on the MSE to the input); the
frozen structure paths are not touched. After every round but the last: paths whose
removal changes the render by at most ``remove_threshold`` (sum of absolute differences
over pixels and channels, at 512 x 512, scaled by area) are removed; two visual paths
overlapping on at least ``merge_min_overlap`` pixels with RGBA fills within
``merge_colour_distance`` (L1) are merged into one traced path on top; then
``cleanup_iterations`` more steps. Lengths are pixels at 512 px, scaled to the canvas;
so is Adam's step for the points (``lr_points``), so that a path travels the same share of
the picture in a round at any canvas size. ``lr_points_flat`` (not in the paper), when
given, replaces it on flat-colour artwork (``stages.segment.is_flat``): there the error
left is along exact edges, which a smaller step fits better, while a photo's paths have
texture to cross. ``min_region_area_flat`` (not in the paper), when given, replaces
``min_region_area`` there: flat artwork whose structure fits its edges leaves error
regions of a pixel or two along them, and a path placed on one ends as a speck that mends
that pixel at the canvas size and shows as a fleck when the SVG is drawn larger; a photo's
small regions are its texture.

``final_cleanup`` (not in the paper): the last round's paths are judged by the same
removal rule too (no merging, no more steps): ``plain``, those lying mostly (half their
pixels) on the input's plain background, slivers of its colour that mend anti-aliased
edges and would be background drawn again in front of the objects, and there every path
of the background's colour goes whose removal changes the render by at most
``patch_threshold`` (as ``remove_threshold``; null: visible or not): a patch over another
path's overshoot of a pixel or two, which a designer would only have to delete. A patch
over more stays: a frozen structure path that cuts across a notch of the background
(a beetle's, between its wing and head) would show a wedge of its colour there; ``all``,
every path, so an image that is done before the budget keeps no nearly invisible slivers
(flat artwork keeps about a quarter of its paths, at some fidelity); ``none``, the paper.
Each removal is judged alone, so many of them can add up to a visible loss; with
``final_cleanup_tolerance`` the removals of ``all`` together raise the squared error by at
most that share of it, the cheapest judged first, so that a larger budget, which leaves more
such paths, does not end further from the input.

``skip_after_idle`` (not in the paper): a middle round after the first whose clean-up kept
less than this share of the paths it added shows that no error region is left that a path
survives on; the remaining middle rounds, which would add and remove as many, are skipped
and the last round follows. Round 0 adds the most paths (``add_fraction`` of the whole
budget less the structure, where the budget is short of the error regions), so its share
can fall with the budget for the same survivors: judged on it, a 256-path run of the lime
once skipped after round 0 (10 of 135 kept) where the 128-path run went on (13 of 58), and
drew worse with more paths. A round that starts with no visual path and keeps none also
skips to the last (whatever ``skip_after_idle``): it leaves the scene as it found it, so
each middle round after it would repeat it exactly (a third of Stage II on an image the
structure already draws). ``plateau_tolerance`` ends a round's steps once the loss stops
falling. ``keep_best`` (not in the paper) ends the last round's steps, which give the
SVG, on the scene of lowest loss they passed through, the last included: steps of a point
or two on paths a pixel wide could leave it with a higher loss than it started from, and
then a larger budget drew worse (an emoji at 0.000037 with 64 paths, 0.000043 with 128).
A middle round's end is only the next round's start; kept there too, the best scenes
steered the later rounds of a photo worse (coffee 6 % above at 128 paths).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage
from tqdm import tqdm

from pipeline import Stage, UserError, check_flag, check_seed
from stages.images import REFERENCE_SIZE, check_filter, draws_background_again, length_scale, mostly_inside, prefilter_for
from stages.init_paths import check_outline, outline_tolerance, trace_path
from stages.masks import BoxedMask

# torch and the vector core are imported where they are used: a fully cached run never needs them.
if TYPE_CHECKING:
    import torch

    from vector.scene import Scene

log = logging.getLogger(__name__)


def error_regions(error: np.ndarray, bins: int, count: int, min_area: float,
                  owner: np.ndarray | None = None) -> list[np.ndarray]:
    """The ``count`` largest connected regions of equal error bin, as boolean masks.

    ``error`` (H, W) >= 0, zero where nothing needs fixing; bins are error quantiles of
    the non-zero pixels; regions are 4-connected; ties keep the lower bin first. With
    ``owner`` (H, W) int (which object each pixel shows), a region never crosses from one
    owner to another, so each new path starts inside one object.
    """
    positive = error > 0
    if count <= 0 or not positive.any():
        return []
    edges = np.unique(np.quantile(error[positive], np.linspace(0.0, 1.0, bins + 1)))
    index = np.where(positive, np.digitize(error, edges[1:-1]), -1)
    if owner is not None:
        index = np.where(positive, index * (int(owner.max()) + 1) + owner, -1)
    from skimage.measure import label

    # Every bin's regions in one labelling: connected pixels of one value share a label, and
    # labels count in scan order, so within a bin they keep the order of a bin-by-bin pass.
    labels = label(index + 1, background=0, connectivity=1)
    sizes = np.bincount(labels.ravel())
    found = np.flatnonzero(sizes >= max(min_area, 1))
    found = found[found > 0]
    if not len(found):
        return []
    value = np.zeros(len(sizes), index.dtype)
    value[labels.ravel()] = index.ravel()  # one bin per label: whichever pixel writes last agrees
    value = value[found]
    order = np.lexsort((found, value, -sizes[found]))[:count]
    return [labels == found[k] for k in order]


def grow_regions(regions: list[np.ndarray], error_parts: np.ndarray, distance: float = np.inf) -> list[np.ndarray]:
    """The ``regions`` (boolean (H, W) each, disjoint) grown over the error left around
    them: every pixel of a connected part of ``error_parts`` ((H, W), non-zero where there
    is error; parts of different values never join) within ``distance`` px of a region in
    that part goes to the nearest of them. A part with no region stays unclaimed."""
    from scipy import ndimage
    from skimage.measure import label

    if not regions:
        return regions
    parts = label(error_parts, background=0, connectivity=1)
    seeds = np.zeros(parts.shape, np.int32)
    for k, region in enumerate(regions):
        seeds[region] = k + 1
    claimed = np.zeros(parts.shape, np.int32)
    boxes = ndimage.find_objects(parts)
    for part in np.unique(parts[(seeds > 0) & (parts > 0)]):
        box = boxes[part - 1]
        inside = parts[box] == part
        local = np.where(inside, seeds[box], 0)
        far, (rows, cols) = ndimage.distance_transform_edt(local == 0, return_indices=True)
        reached = inside & (far <= distance)
        claimed[box][reached] = local[rows, cols][reached]
    return [claimed == k + 1 for k in range(len(regions))]


def error_segments(render: np.ndarray, target: np.ndarray, count: int, most_threshold: float) -> tuple[list[np.ndarray], float]:
    """SGLIVE's gradient-aware segmentation of the error: the ``count`` segments of most
    error, as boolean (H, W) masks, largest summed error first, and the error threshold used.

    ``render`` and ``target`` (H, W, 3) in [0, 1]. The error is the squared difference summed
    over the channels; below a threshold (Otsu's of the error, kept within [0.04,
    ``most_threshold``]) it counts as none. The segments are the watershed basins of the
    edges of the remaining difference (its Laplacian, cut by the lowest of multi-level
    Otsu's thresholds and closed), so one segment is one area of smoothly varying error,
    however large. A segment whose mean error is under the threshold needs no path, and the
    first basin in scan order is taken as the background and never gets one.
    """
    from skimage.filters import threshold_multiotsu, threshold_otsu
    from skimage.segmentation import watershed

    diff = np.asarray(render, np.float64) - np.asarray(target, np.float64)
    error = (diff ** 2).sum(-1)
    if count <= 0 or not error.max() > 0:
        return [], most_threshold
    threshold = float(min(max(threshold_otsu(error), 0.04), most_threshold))
    diff[error < threshold] = 0.0
    kernel = np.ones((3, 3))
    kernel[1, 1] = -8.0
    edges = sum(np.abs(ndimage.correlate(diff[..., c], kernel, mode="mirror")) for c in range(diff.shape[-1]))
    edges /= max(edges.max(), 1.0)
    levels = np.unique(edges)
    # Multi-level Otsu needs three grey levels; with fewer, every non-zero pixel is an edge.
    cut = threshold_multiotsu(edges)[0] if len(levels) >= 3 else (levels[-1] if levels[-1] > 0 else np.inf)
    cross = ndimage.generate_binary_structure(2, 1)
    closed = ndimage.binary_erosion(ndimage.binary_dilation(edges >= cut, cross), cross, border_value=1)
    # Basins grow from the regional minima (the edge-free areas), 8-connected: the rule
    # SGLIVE's release gets from scikit-image when it asks for "connectivity=4" in 2-D.
    labels = watershed(closed.astype(np.uint8), connectivity=2)
    areas = np.bincount(labels.ravel())
    summed = np.bincount(labels.ravel(), weights=np.where(error >= threshold, error, 0.0).ravel(), minlength=len(areas))
    candidates = [k for k in np.flatnonzero(areas)[1:] if summed[k] >= threshold * areas[k]]
    candidates.sort(key=lambda k: (-summed[k], k))
    return [labels == k for k in candidates[:count]], threshold


def boundary_weight(mask: np.ndarray, distance: float) -> np.ndarray:
    """LIVE's UDF weight (H, W) in [0, 1]: 1 on the boundary of ``mask`` (bool (H, W)),
    falling linearly to 0 at ``distance`` pixels from it, inside and outside alike; all 0
    when the mask is empty or full (there is no boundary)."""
    if not mask.any() or mask.all():
        return np.zeros(mask.shape, np.float32)
    # A pixel's distance to the nearest pixel of the other side, less half a pixel: the
    # boundary runs between the two.
    unsigned = ndimage.distance_transform_edt(mask) + ndimage.distance_transform_edt(~mask) - 0.5
    return np.clip(1.0 - unsigned / distance, 0.0, 1.0).astype(np.float32)


def schedule_blocks(schedule: list[int], start: int, num_paths: int) -> list[int]:
    """The blocks of paths a schedule adds to go from ``start`` to ``num_paths`` paths: its
    sizes in order, the last one repeated, the final block cut to what is missing."""
    blocks, total = [], start
    while total < num_paths:
        size = int(schedule[min(len(blocks), len(schedule) - 1)])
        blocks.append(min(size, num_paths - total))
        total += blocks[-1]
    return blocks


class VisualRefinement(Stage):
    VERSION = 1
    LIBRARIES = ("torch", "numpy", "scipy", "opencv-contrib-python-headless")

    def __init__(self, num_paths: int, rounds: int = 5, add_fraction: float = 0.6, iterations: int = 100,
                 cleanup_iterations: int = 50, error_threshold: float = 0.025, bins: int = 137,
                 min_region_area: float = 1.0, min_region_area_flat: float | None = None,
                 epsilon: float = 5.0, bridge_width: float = 3.0,
                 insert_cover: float = 0.7, insert_area_ratio: float = 1.1, remove_threshold: float = 7.0,
                 merge_min_overlap: float = 3.0, merge_colour_distance: float = 0.1, lr_points: float = 2.0,
                 lr_points_flat: float | None = None, lr_colours: float = 0.01, betas=(0.9, 0.9), eps: float = 1e-6,
                 background=(1.0, 1.0, 1.0),
                 schedule=None, cleanup: bool = True, init_shape: str = "trace", init_radius: float | None = None,
                 udf_distance: float | None = None, xing_weight: float = 0.0, contain_weight: float = 0.0,
                 outline: str = "polygon", fit_tolerance: float = 1.0, split_at_objects: bool = False,
                 contain_in: str = "segment", plain_background: float | None = None, plateau_tolerance: float = 0.0,
                 plateau_window: int = 10, skip_after_idle: float = 0.0, final_cleanup: str = "none",
                 patch_threshold: float | None = None, final_cleanup_tolerance: float | None = None,
                 keep_best: bool = False, random_positions: bool = False, init_regions: str = "bins",
                 segment_weight: float | None = None, clear_weight: float = 0.0, grow_distance: float = 0.0, seed: int = 0, device: str = "cpu", filter_radius: float | None = None, filter_radius_photo: float | None = None):
        self.keep_best = check_flag(keep_best, "visual.keep_best")
        self.random_positions, self.seed = check_flag(random_positions, "visual.random_positions"), check_seed(seed, "visual.seed")
        self._rng = None  # random_positions' generator, seeded anew by run()
        self.filter_radius, self.filter_radius_photo = check_filter(filter_radius, filter_radius_photo, "visual")
        if final_cleanup not in ("none", "plain", "all"):
            raise UserError(f"visual.final_cleanup must be none, plain or all, got {final_cleanup!r}")
        self.final_cleanup = final_cleanup
        self.patch_threshold = None if patch_threshold is None else float(patch_threshold)
        if final_cleanup_tolerance is not None and not final_cleanup_tolerance >= 0:
            raise UserError(f"visual.final_cleanup_tolerance must be >= 0 (or null), got {final_cleanup_tolerance!r}")
        self.final_cleanup_tolerance = None if final_cleanup_tolerance is None else float(final_cleanup_tolerance)
        if not 0 <= skip_after_idle <= 1:
            raise UserError(f"visual.skip_after_idle must be in [0, 1], got {skip_after_idle!r}")
        self.skip_after_idle = float(skip_after_idle)
        if plateau_tolerance < 0 or plateau_window < 1:
            raise UserError("visual.plateau_tolerance must be >= 0 and visual.plateau_window >= 1")
        self.plateau_tolerance, self.plateau_window = float(plateau_tolerance), int(plateau_window)
        self.plain_background = None if plain_background is None else float(plain_background)
        self._plain = None  # the input's plain background (H, W) bool, set by run()
        self._plain_colour = None  # its mean RGB in [0, 1], set with it
        self._flat = False  # whether the input is flat-colour artwork, set by run() where it matters
        check_outline(outline, fit_tolerance, "visual")
        if contain_in not in ("segment", "structure"):
            raise UserError(f"visual.contain_in must be segment or structure, got {contain_in!r}")
        self.split_at_objects, self.contain_in = check_flag(split_at_objects, "visual.split_at_objects"), contain_in
        self.outline, self.fit_tolerance = outline, float(fit_tolerance)
        if rounds < 1 or not 0 < add_fraction <= 1 or bins < 1:
            raise UserError("visual.rounds and visual.bins must be >= 1, visual.add_fraction in (0, 1]")
        if iterations < 0 or cleanup_iterations < 0:
            raise UserError("visual.iterations and visual.cleanup_iterations must be >= 0")
        self.num_paths, self.rounds, self.add_fraction = int(num_paths), int(rounds), float(add_fraction)
        self.iterations, self.cleanup_iterations = int(iterations), int(cleanup_iterations)
        self.error_threshold, self.bins, self.min_region_area = float(error_threshold), int(bins), float(min_region_area)
        self.epsilon, self.bridge_width = float(epsilon), float(bridge_width)
        self.insert_cover, self.insert_area_ratio = float(insert_cover), float(insert_area_ratio)
        self.remove_threshold, self.merge_min_overlap = float(remove_threshold), float(merge_min_overlap)
        self.merge_colour_distance = float(merge_colour_distance)
        self.lr_points, self.lr_colours, self.betas, self.eps = float(lr_points), float(lr_colours), tuple(betas), float(eps)
        self.lr_points_flat = None if lr_points_flat is None else float(lr_points_flat)
        if min_region_area < 0 or not (min_region_area_flat is None or min_region_area_flat >= 0):
            raise UserError(f"visual.min_region_area and min_region_area_flat must be >= 0 (px at 512), "
                            f"got {min_region_area!r} and {min_region_area_flat!r}")
        self.min_region_area_flat = None if min_region_area_flat is None else float(min_region_area_flat)
        self.background = tuple(float(c) for c in background)
        self.schedule = None if schedule is None else [int(n) for n in schedule]
        if self.schedule is not None and (not self.schedule or min(self.schedule) < 1):
            raise UserError("visual.schedule must be a list of positive block sizes")
        if init_shape not in ("trace", "circle"):
            raise UserError(f"visual.init_shape must be trace or circle, got {init_shape!r}")
        if init_radius is not None and init_radius <= 0:
            raise UserError(f"visual.init_radius must be > 0 px (or null), got {init_radius!r}")
        if udf_distance is not None and udf_distance <= 0:
            raise UserError(f"visual.udf_distance must be > 0 px (or null), got {udf_distance!r}")
        if xing_weight < 0:
            raise UserError(f"visual.xing_weight must be >= 0, got {xing_weight!r}")
        if contain_weight < 0:
            raise UserError(f"visual.contain_weight must be >= 0, got {contain_weight!r}")
        if not clear_weight >= 0:
            raise UserError(f"visual.clear_weight must be >= 0, got {clear_weight!r}")
        self.clear_weight = float(clear_weight)
        if isinstance(grow_distance, bool) or not isinstance(grow_distance, (int, float)) \
                or not 0 <= grow_distance < float("inf"):
            raise UserError(f"visual.grow_distance must be a number >= 0 (px at 512), got {grow_distance!r}")
        self.grow_distance = float(grow_distance)
        self._clear = None  # a transparent input's fully clear pixels, 1.0 (H, W), set by run() where clear_weight counts
        self.udf_distance = None if udf_distance is None else float(udf_distance)
        self.xing_weight, self.contain_weight = float(xing_weight), float(contain_weight)
        self.cleanup, self.init_shape, self.device = check_flag(cleanup, "visual.cleanup"), init_shape, device
        self.init_radius = None if init_radius is None else float(init_radius)
        if init_regions not in ("bins", "segments"):
            raise UserError(f"visual.init_regions must be bins or segments, got {init_regions!r}")
        if segment_weight is not None and not 0 <= segment_weight <= 1:
            raise UserError(f"visual.segment_weight must be in [0, 1] (or null), got {segment_weight!r}")
        self.init_regions = init_regions
        self.segment_weight = None if segment_weight is None else float(segment_weight)

    # -- pieces of a round ----------------------------------------------------------------
    def _render(self, scene: Scene) -> torch.Tensor:
        import torch

        from vector.raster import render_scene

        with torch.no_grad():
            return render_scene(scene, self._bg)

    def add_paths(self, scene: Scene, count: int, image: np.ndarray, quantised: np.ndarray, share: float = 1.0) -> int:
        """Add paths at the largest error regions (with ``init_regions: segments``, SGLIVE's
        segments of most error): ``share`` of the ``count`` largest (of all of them when they
        are fewer), at least one, each grown over the error within ``grow_distance`` of it
        (``grow_regions``); return how many were added."""
        from vector.raster import scene_masks

        render = self._render(scene).cpu().numpy()
        structure = [k for k, p in enumerate(scene.paths) if p.frozen]
        structure_masks = scene_masks(scene.select(lambda p: p.frozen))
        if self.init_regions == "segments":
            regions, threshold = error_segments(render, quantised, count, self.error_threshold)
        else:
            error = ((render - quantised) ** 2).sum(-1)
            error[error < self.error_threshold] = 0.0
            owner = None
            if self.split_at_objects and len(structure_masks):
                # The front-most structure path at each pixel: the object the pixel shows.
                owner = (len(structure_masks) - 1 - np.argmax(structure_masks[::-1], axis=0)) * structure_masks.any(0)
            if self._plain is not None:
                # Where the image shows its plain background, a path of its colour would be a
                # patch over some other path's overshoot: leave that error to the overshooting
                # path, which the fidelity loss pulls back.
                error[self._plain] = 0.0
            # The smallest region scales with the canvas side, not its area: the error left
            # after the structure is mostly slivers along edges, of a width in pixels that
            # does not grow with the canvas, so their area grows with the side. Scaled by the
            # area, a 512 px canvas found no region left to place a path in long before the
            # budget was spent.
            least = self.min_region_area_flat if self._flat and self.min_region_area_flat is not None else self.min_region_area
            regions = error_regions(error, self.bins, count, least * self._scale, owner)
        regions = regions[:max(1, int(share * len(regions)))]
        if self.grow_distance and self.init_regions == "bins":
            # A thin anti-aliased stroke changes shade pixel by pixel, so its error falls in
            # many bins: grown, the round's regions share it out, instead of each new path
            # starting as a dot on a few of its pixels.
            regions = grow_regions(regions, np.where(error > 0, 1 if owner is None else owner + 1, 0),
                                   self.grow_distance * self._scale)
        self._queried = np.zeros(render.shape[:2], bool)  # this round's: SGLIVE segments anew each block
        for region in regions:
            self._queried |= region
        # LIVE's release never stops short of its budget: with no error region left, a path
        # starts at a uniformly random point, in the input's colour there.
        randoms = []
        if self.random_positions and count > len(regions):
            if self.init_regions == "segments":
                randoms = self.points_where_brighter(render, quantised, threshold, count - len(regions))
                self._queried[:] = True  # SGLIVE's: a block gone random counts the whole canvas as its segments
            else:
                randoms = self.random_points(scene, count - len(regions))
        structure_areas = structure_masks.reshape(len(structure_masks), scene.width * scene.height).sum(1)
        for region in regions:
            points = self.new_path(region)
            fill = (*image[region].mean(0), 1.0)
            area = region.sum()
            host = None
            for k, mask, mask_area in zip(structure, structure_masks, structure_areas):
                if mask_area and (region & mask).sum() >= self.insert_cover * mask_area and area > self.insert_area_ratio * mask_area:
                    host = k  # the front-most structure path it swallows
            if host is None:
                scene.append(points, fill, layer=self._visual_layer, role="visual")
            else:
                scene.insert(host, points, fill, layer=scene.paths[host].layer, role="visual")
                structure = [k + (k >= host) for k in structure]
        from vector.geometry import circle_points

        radius = max(0.5, (self.init_radius or 10.0) * self._scale)
        for x, y in randoms:
            colour = image[min(int(y), scene.height - 1), min(int(x), scene.width - 1)]
            scene.append(circle_points(x, y, radius), (*colour, 1.0), layer=self._visual_layer, role="visual")
        return len(regions) + len(randoms)

    def random_points(self, scene: Scene, count: int) -> list[tuple[float, float]]:
        """``count`` (x, y) points uniform over the canvas, pixels, from the stage's seeded
        generator (none for ``count`` <= 0)."""
        return [(float(self._rng.uniform(0, scene.width)), float(self._rng.uniform(0, scene.height)))
                for _ in range(max(0, count))]

    def points_where_brighter(self, render: np.ndarray, target: np.ndarray, threshold: float,
                              count: int) -> list[tuple[float, float]]:
        """SGLIVE's fallback: ``count`` (x, y) pixel centres drawn with a probability that grows
        with how much brighter the render is than ``target`` there (its difference summed over
        the channels, ignored where the squared error is under ``threshold``, plus 0.01,
        within [0, 1]); uniform where it is nowhere brighter."""
        diff = render.astype(np.float64) - target
        diff[(diff ** 2).sum(-1) < threshold] = 0.0
        chance = np.clip(diff.sum(-1) + 0.01, 0.0, 1.0).ravel()
        if chance.sum() < 1e-3:
            chance = np.ones_like(chance)
        picks = self._rng.choice(chance.size, size=count, p=chance / chance.sum())
        width = render.shape[1]
        return [(float(k % width) + 0.5, float(k // width) + 0.5) for k in picks]

    def trace(self, region: np.ndarray):
        """The outline of a region, as the structure paths are traced (``init_paths``)."""
        return trace_path(region, self.epsilon * self._scale, self.bridge_width * self._scale, self.outline,
                          outline_tolerance(self.fit_tolerance, self._scale))

    def new_path(self, region: np.ndarray):
        """A path for an error region: its traced outline, or (LIVE) a circle: of the region's
        area at its centroid, or of ``init_radius`` at the region's pixel nearest its centroid
        (LIVE's rule, which keeps the centre inside a region that is not convex)."""
        if self.init_shape == "trace":
            return self.trace(region)
        from vector.geometry import circle_points

        rows, cols = np.nonzero(region)
        if self.init_radius is None:
            radius = max(1.0, float(np.sqrt(len(rows) / np.pi)))
            return circle_points(float(cols.mean()) + 0.5, float(rows.mean()) + 0.5, radius)
        nearest = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
        return circle_points(float(cols[nearest]) + 0.5, float(rows[nearest]) + 0.5, max(0.5, self.init_radius * self._scale))

    def optimise(self, scene: Scene, target: torch.Tensor, steps: int, label: str,
                 new: frozenset = frozenset(), keep_best: bool = False) -> list[float]:
        """Adam on the visual paths' points and fills against ``target``; return the losses.

        ``new``: ids of the paths added this round, which LIVE's losses look at: with
        ``udf_distance`` the squared error counts only near their boundary (and near those of
        earlier rounds, whose weights are kept), with ``xing_weight`` their self-crossing.
        ``keep_best``: end on the points and fills of lowest loss the steps passed through.
        """
        import torch

        from torch.nn.functional import mse_loss

        from vector.geometry import crossing_penalty
        from vector.optim import Adam
        from vector.raster import FrozenPart, composite, cover

        movable = [k for k, p in enumerate(scene.paths) if not p.frozen]
        if not movable or steps == 0:
            return []
        moving = [not p.frozen for p in scene.paths]
        fixed_fills = torch.stack([p.fill for p in scene.paths])
        # The frozen paths do not move in here: drawn or covered once, not once a step.
        frozen = FrozenPart([p.points for p in scene.paths], fixed_fills, moving,
                            scene.width, scene.height, self._bg, [p.contours for p in scene.paths],
                            [p.id for p in scene.paths])
        index = torch.tensor(movable)
        fills = fixed_fills[index].clone().requires_grad_()
        # The moving points are one tensor, seen per path through views: Adam's step is then a
        # few kernels, not a few per path (the same updates, element by element).
        sizes = [scene.paths[k].points.shape[0] for k in movable]
        flat = torch.cat([scene.paths[k].points for k in movable]).clone().requires_grad_()
        step = self.lr_points_flat if self._flat and self.lr_points_flat is not None else self.lr_points
        optimizer = Adam([{"params": [flat], "lr": step * self._scale},
                           {"params": [fills], "lr": self.lr_colours}], betas=self.betas, eps=self.eps)
        slot = {k: j for j, k in enumerate(movable)}
        fresh = [k for k, p in enumerate(scene.paths) if p.id in new and not p.frozen]
        outside = self.outside_of_segments(scene, movable) if self.contain_weight else {}

        def objective():
            weight = selected = None
            all_fills = fixed_fills.index_put((index,), fills)
            moved = flat.split(sizes)
            cov = frozen.coverage(moved)
            image = composite(cov, all_fills, frozen.backdrop)
            if self.udf_distance is None and self.segment_weight is None:
                loss = mse_loss(image, target)  # one kernel each way, not four
            else:
                error = ((image - target) ** 2).mean(-1)
                with torch.no_grad():
                    if self.udf_distance is None:
                        weight = np.zeros(tuple(error.shape), np.float32)
                    else:
                        weight = np.clip(boundary_weight(cov.union(fresh, 0.5),
                                                         self.udf_distance * self._scale) + self._kept_weight, 0.0, 1.0)
                    used = weight
                    if self.segment_weight is not None:
                        # SGLIVE's segmentation-guided weight: inside the new paths, where they
                        # lie on the segments they were placed at, the error counts at least
                        # segment_weight; elsewhere the UDF weight loses that share.
                        selected = cov.union(fresh, 0.99) & self._queried
                        chosen = selected | self._kept_selected
                        used = np.clip(np.where(chosen, weight, weight * (1.0 - self.segment_weight)),
                                       chosen * self.segment_weight, 1.0).astype(np.float32)
                loss = (error * torch.as_tensor(used, device=error.device)).mean()
            if self._clear is not None:
                loss = loss + self.clear_weight * (cover(cov.only(moving), all_fills) * self._clear).square().mean()
            if outside:
                loss = loss + self.contain_weight * torch.stack(
                    [self.share_outside(cov, k, mask) for k, mask in outside.items()]).mean()
            if self.xing_weight and fresh:
                loss = loss + self.xing_weight * torch.stack(
                    [crossing_penalty(moved[slot[k]], scene.paths[k].contours) for k in fresh]).mean()
            return loss, weight, selected

        losses, weight, selected, best = [], None, None, None
        for _ in tqdm(range(steps), desc=label, leave=False, disable=None):
            optimizer.zero_grad()
            loss, weight, selected = objective()
            losses.append(loss.item())
            if keep_best and (best is None or losses[-1] < best[0]):
                best = (losses[-1], flat.detach().clone(), fills.detach().clone())
            loss.backward()
            optimizer.step()
            with torch.no_grad():
                fills.clamp_(0.0, 1.0)
            if self.plateaued(losses):
                break
        if best is not None:
            # Adam's steps of a point or two on paths a pixel wide can end a round on a worse
            # scene than one it passed through: keep the best of them, the last step included.
            with torch.no_grad():
                if objective()[0].item() > best[0]:
                    flat, fills = best[1], best[2]
        if self.udf_distance is not None:
            self._kept_weight = weight
        if selected is not None:
            self._kept_selected |= selected
        with torch.no_grad():
            for j, (k, moved) in enumerate(zip(movable, flat.detach().split(sizes))):
                scene.paths[k].points = moved.clone()
                scene.paths[k].fill = fills[j].detach().clone()
        return losses

    def plateaued(self, losses: list[float]) -> bool:
        """Whether the loss has stopped moving: the mean of the last ``plateau_window`` steps
        is less than ``plateau_tolerance`` (relative) below that of the window before. Never
        with a tolerance of 0, which keeps the paper's fixed schedule."""
        window = self.plateau_window
        if self.plateau_tolerance <= 0 or len(losses) < 2 * window:
            return False
        before, recent = sum(losses[-2 * window:-window]), sum(losses[-window:])
        return before - recent <= self.plateau_tolerance * before

    def outside_of_segments(self, scene: Scene, movable: list[int]) -> dict:
        """For each movable path (index -> float tensor (H, W), 1 outside): the pixels outside
        its segment (an input segment, or a structure path's shape with ``contain_in:
        structure``), the smallest of the segments that share the most pixels with it (fixed
        at a path's first optimisation, from its shape then)."""
        import torch

        from vector.raster import scene_masks

        unknown = scene.select(lambda p: not p.frozen and p.id not in self._segment_of)
        if len(unknown):
            flat = self._segments.reshape(len(self._segments), -1).astype(np.float32)
            shared = scene_masks(unknown).reshape(len(unknown), -1).astype(np.float32) @ flat.T
            areas = flat.sum(1)
            for row, path in enumerate(unknown.paths):
                best = np.flatnonzero(shared[row] == shared[row].max())
                self._segment_of[path.id] = int(best[np.argmin(areas[best])])
        device = scene.paths[movable[0]].points.device if movable else None
        return {k: torch.as_tensor(~self._segments[self._segment_of[scene.paths[k].id]], dtype=torch.float32,
                                   device=device) for k in movable}

    @staticmethod
    def share_outside(cov, k: int, outside: torch.Tensor) -> torch.Tensor:
        """The share of path ``k``'s coverage (differentiable) lying where ``outside`` is 1."""
        x0, y0, x1, y1 = cov.boxes[k]
        if x1 <= x0 or y1 <= y0:
            return cov.values.new_zeros(())
        crop = cov.crop(k)
        return (crop * outside[y0:y1, x0:x1]).sum() / crop.sum().clamp_min(1.0)

    def mostly_on_plain_background(self, scene: Scene) -> set[int]:
        """Indices of the paths with at least half their pixels on the input's plain background."""
        from vector.raster import scene_masks

        return set(np.flatnonzero(mostly_inside(scene_masks(scene), self._plain)).tolist())

    def background_patches(self, scene: Scene) -> set[int]:
        """Indices of the visual paths that draw the plain background again
        (``stages.images.draws_background_again``, within ``plain_background``): patches
        that hide another path's overshoot."""
        import torch

        from vector.raster import scene_masks

        if self._plain is None:
            return set()
        fills = torch.stack([p.fill for p in scene.paths]).detach().cpu().numpy()
        again = draws_background_again(fills, scene_masks(scene), self._plain, self._plain_colour, self.plain_background)
        return {k for k in np.flatnonzero(again).tolist() if not scene.paths[k].frozen}

    @staticmethod
    def drop(scene: Scene, indices: set[int]) -> int:
        """Remove the paths at ``indices``; return how many."""
        scene.paths = [p for k, p in enumerate(scene.paths) if k not in indices]
        return len(indices)

    def remove_invisible(self, scene: Scene, among: set[int] | None = None, threshold: float | None = None,
                         target: torch.Tensor | None = None, tolerance: float | None = None) -> int:
        """Drop visual paths (of the indices ``among``, None = all) whose absence changes the
        render by <= ``threshold`` (at 512 x 512; None = ``remove_threshold``).

        With ``target`` (H, W, 3) in [0, 1] and ``tolerance``, the removals together raise
        the squared error to the target by at most ``tolerance`` times what it was: the paths
        whose absence costs least are judged first, and a path whose removal would break the bound stays.
        """
        import torch

        from vector.raster import composite_box, removal_change, scene_coverage

        threshold = (self.remove_threshold if threshold is None else threshold) * self._area
        if not scene.paths:
            return 0
        bounded = target is not None and tolerance is not None
        with torch.no_grad():
            cov = scene_coverage(scene)
            fills = torch.stack([p.fill for p in scene.paths])
            candidates = [k for k, path in enumerate(scene.paths)
                          if not path.frozen and (among is None or k in among)]
            removed: set[int] = set()
            if bounded:
                current = composite_box(cov, fills, self._bg, (0, 0, cov.width, cov.height))
                allowed = float(tolerance) * float(((current - target) ** 2).double().sum())

                def cost(k: int) -> tuple[float, float, torch.Tensor | None]:
                    """Path k left out of the render left by the removals so far: how much the
                    render changes (as ``removal_change``), the squared error it adds, and its
                    box without it."""
                    x0, y0, x1, y1 = cov.boxes[k]
                    if x1 <= x0 or y1 <= y0:
                        return 0.0, 0.0, None
                    keep = [j != k and j not in removed for j in range(len(scene))]
                    without = composite_box(cov.only(keep), fills, self._bg, cov.boxes[k])
                    now, goal = current[y0:y1, x0:x1], target[y0:y1, x0:x1]
                    return (float((now - without).abs().double().sum()),
                            float(((without - goal) ** 2).double().sum() - ((now - goal) ** 2).double().sum()),
                            without)

                candidates.sort(key=lambda k: cost(k)[1])
            # One path at a time, each judged in the render left by the removals before it.
            for k in candidates:
                if not bounded:
                    kept = cov.only([j not in removed for j in range(len(scene))])
                    if removal_change(kept, fills, self._bg, k) <= threshold:
                        removed.add(k)
                    continue
                change, added, without = cost(k)
                if change > threshold or added > allowed:
                    continue
                allowed -= max(added, 0.0)
                if without is not None:
                    x0, y0, x1, y1 = cov.boxes[k]
                    current[y0:y1, x0:x1] = without
                removed.add(k)
        return self.drop(scene, removed)

    def merge_similar(self, scene: Scene) -> int:
        """Merge overlapping visual-layer paths of near-equal fill; return how many merges."""
        import torch

        from vector.raster import scene_coverage
        from vector.scene import Scene

        candidates = [k for k, p in enumerate(scene.paths) if not p.frozen and p.layer == self._visual_layer]
        if len(candidates) < 2:
            return 0
        with torch.no_grad():
            cov = scene_coverage(Scene(scene.width, scene.height, [scene.paths[k] for k in candidates]))
        fills = torch.stack([scene.paths[k].fill for k in candidates]).numpy()
        distance = np.abs(fills[:, None, :] - fills[None, :, :]).sum(-1)
        min_overlap = max(1.0, self.merge_min_overlap * self._area)
        # Shared pixels (coverage >= 0.5 in both) are counted only for pairs of near-equal fill,
        # inside the meeting of their boxes: dense masks of every path cost a canvas each
        # (half a gigabyte of floats at 1024 px) for the few pairs that can merge.
        boxed: dict[int, BoxedMask] = {}

        def drawn(k: int) -> BoxedMask:
            if k not in boxed:
                crop = cov.crop(k).numpy() >= 0.5
                boxed[k] = BoxedMask(cov.boxes[k][1], cov.boxes[k][0], crop, int(np.count_nonzero(crop)))
            return boxed[k]

        pairs = []
        for a, b in zip(*np.nonzero(np.triu(distance <= self.merge_colour_distance, 1))):
            shared = drawn(a).intersection(drawn(b))
            if shared >= min_overlap:
                pairs.append((shared, int(a), int(b)))
        pairs.sort(key=lambda item: -item[0])
        used: set[int] = set()
        merged = []
        for _, a, b in pairs:
            if a in used or b in used:
                continue
            used |= {a, b}
            union = (cov.dense(a) >= 0.5).numpy() | (cov.dense(b) >= 0.5).numpy()
            merged.append((self.trace(union),
                           (fills[a] + fills[b]) / 2.0))
        gone = {candidates[k] for k in used}
        scene.paths = [p for k, p in enumerate(scene.paths) if k not in gone]
        for points, fill in merged:
            scene.append(points, fill, layer=self._visual_layer, role="visual")
        return len(merged)

    def blocks(self, start: int) -> list[int] | None:
        """Block sizes from ``schedule`` from ``start`` paths until ``num_paths``, or None."""
        if self.schedule is None:
            return None
        return schedule_blocks(self.schedule, start, self.num_paths) or [0]

    # -- the stage ----------------------------------------------------------------------
    def run(self, scene: dict, image: dict, masks: dict | None = None) -> dict:
        """``masks``: the segment stage's artifact, whose masks of the input (level 0) are the
        segments that ``contain_weight`` keeps each visual path inside."""
        with prefilter_for(image["image"], self.filter_radius, self.filter_radius_photo):
            return self._refine(scene, image, masks)

    def _refine(self, scene: dict, image: dict, masks: dict | None) -> dict:
        import torch

        from stages.segment import load_masks
        from vector.scene import Scene

        if self.contain_weight and self.contain_in == "structure":
            from vector.raster import scene_masks

            # The frozen structure paths' shapes are the objects; the background path, which
            # covers the whole canvas, holds what lies in no other.
            self._segments = scene_masks(Scene.from_arrays(scene).select(lambda p: p.frozen))
            if not len(self._segments):
                self._segments = np.ones((1, *image["image"].shape[:2]), bool)
        elif self.contain_weight:
            if masks is None:
                raise UserError("visual.contain_weight needs the segment stage: give the visual stage inputs masks: segment")
            self._segments = load_masks(masks)[np.asarray(masks["mask_level"]) == 0]
            if not len(self._segments):
                self._segments = np.ones((1, *image["image"].shape[:2]), bool)
        self._segment_of: dict = {}

        device = torch.device(self.device)
        picture = image["image"]
        self._rng = np.random.default_rng(self.seed)
        self._plain = None
        if self.plain_background is not None:
            from stages.images import plain_background

            plain = plain_background(picture, self.plain_background, alpha=image.get("alpha"))
            self._plain = plain if plain.any() else None
            self._plain_colour = picture[plain].mean(0) if plain.any() else None
        # The error is taken against the quantised input where the colour stage made one.
        quantised = scene.get("quantised", picture)
        scene = Scene.from_arrays(scene, device=device)
        target = torch.as_tensor(picture, device=device)
        self._bg = torch.tensor(self.background, device=device)
        self._clear = None
        if self.clear_weight and image.get("alpha") is not None:
            # Only the fully clear pixels: there the input shows nothing, whatever colour it
            # was composited over.
            self._clear = torch.as_tensor(image["alpha"] < 0.01, dtype=target.dtype, device=device)
        self._scale = length_scale(picture)
        if self.lr_points_flat is not None or self.min_region_area_flat is not None:
            from stages.segment import is_flat

            self._flat = is_flat(picture)
        self._area = picture.shape[0] * picture.shape[1] / REFERENCE_SIZE ** 2
        self._visual_layer = max((p.layer for p in scene.paths), default=-1) + 1
        self._kept_weight = np.zeros(picture.shape[:2], np.float32)
        self._queried = np.zeros(picture.shape[:2], bool)  # the segments the paths were placed at
        self._kept_selected = np.zeros(picture.shape[:2], bool)  # ... where earlier blocks' paths cover them
        structure_points = [p.points.clone() for p in scene.paths if p.frozen]
        history = []
        blocks = self.blocks(len(scene))
        rounds = len(blocks) if blocks is not None else self.rounds
        idle = False  # a middle round kept (almost) none of its paths: go to the last
        # Without a schedule or LIVE's kept weights, what a round does depends on its scene alone.
        repeatable = blocks is None and self.udf_distance is None
        for round_index in range(rounds):
            missing = self.num_paths - len(scene)
            last = round_index == rounds - 1
            if idle and not last:
                continue
            wanted = min(blocks[round_index], missing) if blocks is not None else missing
            share = 1.0 if last or blocks is not None else self.add_fraction
            before = {p.id for p in scene.paths}
            had_visual = any(not p.frozen for p in scene.paths)
            added = self.add_paths(scene, wanted, picture, quantised, share) if wanted > 0 else 0
            new = frozenset(p.id for p in scene.paths if p.id not in before)
            # Only the last round's steps give the SVG; a middle round's end is the next one's start.
            losses = self.optimise(scene, target, self.iterations, f"visual round {round_index}", new,
                                   keep_best=self.keep_best and last)
            steps = len(losses)
            removed = merged = 0
            if not last and self.cleanup:
                removed = self.remove_invisible(scene)
                merged = self.merge_similar(scene)
                losses += self.optimise(scene, target, self.cleanup_iterations, f"clean-up {round_index}")
            elif last and self.final_cleanup == "all":
                removed = self.remove_invisible(scene, target=target, tolerance=self.final_cleanup_tolerance)
            elif last and self.final_cleanup == "plain" and self._plain is not None:
                # No fidelity steps follow: a patch dropped here leaves a few pixels of
                # overshoot, which further steps would only cover with a new patch.
                patches = self.background_patches(scene)
                removed = (self.drop(scene, patches) if self.patch_threshold is None
                           else self.remove_invisible(scene, patches, self.patch_threshold))
                removed += self.remove_invisible(scene, self.mostly_on_plain_background(scene))
            kept = len(scene) - len(before)
            # A round that began and ended with no visual path left the scene as it found it
            # (the structure is frozen): every middle round after it would be a copy.
            unchanged = repeatable and not had_visual and all(p.frozen for p in scene.paths)
            idle = not last and (unchanged or (
                blocks is None and 0 < round_index and added > 0 and kept < self.skip_after_idle * added))
            history.append({"round": round_index, "added": added, "removed": removed, "merged": merged,
                            "paths": len(scene), "steps": steps, "cleanup_steps": len(losses) - steps,
                            "loss": round(losses[-1], 6) if losses else None})
            log.info("visual round %d: +%d -%d merged %d -> %d paths", round_index, added, removed, merged, len(scene))
        frozen = [p for p in scene.paths if p.frozen]
        if len(frozen) != len(structure_points) or not all(torch.equal(p.points, q) for p, q in zip(frozen, structure_points)):
            raise RuntimeError("visual refinement changed a frozen structure path")
        return {**scene.to_arrays(), "rounds": history, "num_paths_requested": self.num_paths}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        count = len(artifact["scene_ids"])
        roles = artifact["scene_roles"]
        metrics = {"visual_paths": int(np.sum(roles == "visual")), "visual_rounds": artifact["rounds"]}
        if count < artifact["num_paths_requested"]:
            metrics["paths_note"] = (f"the image needed {count} of the {artifact['num_paths_requested']} paths asked "
                                     "for: no error region was left to place more")
        return metrics

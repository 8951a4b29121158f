"""Step 3: arrange the masks in layers, back to front.

Layer 0 holds only the full-canvas background mask. Each mask U, in segmentation order
(most simplified level first, largest first), walks the layers from the back; against
each mask M of a layer, with I = |U and M|:

- I / |U or M| > ``duplicate_iou``: U duplicates M, drop U (with ``plain_background``, where
  the image has one, never M the full-canvas mask: the background path draws the plain
  background, and U, not mostly on it, is an object however large);
- I / |M| >= ``swallow_fraction`` and |U| > |M|: U swallows most of a mask from a coarser
  level, drop U;
- I / |U| >= ``inside_fraction`` and |U| < |M|: U lies inside M, try the next layer (a new
  one in front if this was the front one);
- no rule fired for any M of the layer: U joins it.

With ``same_colour`` (an RGB distance; null = off, the paper) and an input image of flat
artwork (``stages.segment.is_flat``: in a photo, two neighbouring regions of one median
colour still differ in texture), a placed mask lying within the front-most mask M it is
inside, with the colour M shows (the median of the input over it, against that over M's
pixels that no later layer covers), is dropped: it is a piece of M that a finer level cut
out (a body split by a highlight), not a part of its own. Drawn in front of M it changes almost no pixel, takes a structure path from the budget
and, being a shape of its own, splits M in two for a click that selects objects. A placed
mask thinner than ``rim_radius`` with the colour a shape it touches shows joins that shape
(``rims``): a finer level's strip along the edge that a coarser level drew a pixel or two
inside; left a mask, recolouring the shape would leave an outline of its old colour.

With ``plain_background`` (an RGB tolerance; null = off), masks lying at least
``background_share`` inside the image's plain background (``stages.images.plain_background``:
the border's colour, connected to the border) are left out, and the others lose what they
cover of it: the background path draws it, and it is not drawn again in front of the objects.
A mask that this cut leaves under ``min_area`` (px at 512, scaled: the segmenter's own
threshold) is left out as the segmenter leaves out smaller pieces: the rest of a shape's
anti-aliased rim, a few pixels that would take a structure path from the budget. So is one
that lost at least half its pixels to the cut and is left thinner than ``rim_radius`` (px
at 512, the radius of the largest disc inside it): the rim of a shape that a coarse level
drew over the background, a strip along the shape's edge that its own path already draws,
traced into a structure path that fits it badly (its IoU with the strip is often under
0.3) and that Stage II cannot move. On a transparent input, a mask lying mostly on the
plain background gives way to its opaque pieces of the background's colour
(``opaque_parts``): the white stripes of a barber pole, which a segmenter that sees only
colour puts in the background's region.

With ``behind_outline`` (px at 512; null = off, the paper), on flat artwork a mask on the
outline of the mask it lies in (a roof on a house's silhouette: a coarse level merged the
wall with its neighbours) is cut out of that container but for a band of that width along
their shared edge (``outline_parts``): the container's path becomes the shape its visible
pixels are, overlapping the part by the band so no crack opens. Parts inside a container
(an eye in a face), parts that would cut it apart (the bars across a mouth) and small ones
(a highlight on the edge) leave it whole, completed behind them.

With ``join_hidden`` (on flat artwork, with ``same_colour``), pieces of one colour of the
most simplified level that a shape in front of them cuts apart (a face that the band of its
glasses cuts into a forehead and a chin) become one shape completed behind it
(``completions``): their convex hull, placed before the level's own masks, so that the
pieces lie inside it with its colour and are dropped, and the shape in front goes a layer
forward. The hull must add at most half what the pieces show (``HIDDEN_ADDED``), next to
none of the plain background, and only shapes lying mostly inside it that do not hold the
pieces: two eyes of one colour are not joined across the face around them, two wheels not
across the white between them, a jar's two panels not across the frame around them.
Pieces under 1 % of the canvas (a pattern's tiles) do not join.

All placed masks are kept here; ``select_structure`` (used by the path initialisation)
applies the structure budget, so that a sweep over ``num_paths`` reuses this stage.
Output artifact: ``masks`` (bit-packed, back to front), ``mask_layer``, ``mask_level``,
``canvas``.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from pipeline import Stage, UserError, check_flag
from stages.images import length_scale
from stages.masks import BoxedMask, pack
from stages.segment import is_flat, load_masks

log = logging.getLogger(__name__)

BACKGROUND_LEVEL = -1
# A piece of a mask lies within it: a mask half outside adds the other half, whatever its colour.
PIECE_INSIDE = 0.95
# A container showing less than this share of its pixels is the sum of the parts in front of
# it (a house's silhouette under its wall, roof and door), and its colour that of all its
# pixels, as the colour stage's flat_min_visible has it. A sheep's silhouette shows its
# outline, 22 % of it.
MIN_SHOWN = 0.1
# A part lies on its container's outline when this share of its edge pixels touch pixels
# outside the container (a roof's upper edge is a third of its edge).
OUTLINE_SHARE = 0.2
# ... and is one of the objects a coarse level merged its container with when it holds at
# least this share of the container's pixels.
PART_SHARE = 0.05
# A container that cutting its outline's parts would leave with less than this share of its
# pixels was the sum of its parts (a silhouette under a wall and a roof): it is kept whole.
MIN_REMAINDER = 0.25
# The pieces of a cut container that count (and stay): a smaller one is a crumb left between parts.
PIECE_SHARE = 0.05
# A shape that a completion hides (``LayerMasks.completions``) lies at least this share inside
# the completed hull: the glasses across a face, not the face around two eyes.
HIDDEN_INSIDE = 0.5
# ... and the hull adds at most this share of the pieces' pixels (a face's forehead and chin
# behind its glasses: 0.4; a tram's white roof and sill behind its red body: more).
HIDDEN_ADDED = 0.5
# ... and the hull's pixels that no mask of the level covers (the crumbs between them) are at
# most this share of what it adds.
HIDDEN_UNCOVERED = 0.1
# Pieces under this share of the canvas are not joined: a pattern's tiles, not a cut shape.
JOIN_MIN_SHARE = 0.01


def _pieces(mask: np.ndarray) -> list[np.ndarray]:
    """The 8-connected pieces of a boolean mask holding at least ``PIECE_SHARE`` of its pixels."""
    from scipy import ndimage

    labels, count = ndimage.label(mask, np.ones((3, 3), bool))
    sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
    return [labels == k + 1 for k in np.flatnonzero(sizes >= PIECE_SHARE * max(int(sizes.sum()), 1))]


def _convex_hull(points: np.ndarray):
    """scipy's convex hull of ``points`` (float (N, 2)), or None when they lie on a line."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return ConvexHull(points)
    except (QhullError, ValueError):
        return None


def _hull_points(mask: BoxedMask) -> np.ndarray:
    """The corners (float (N, 2), row and column in px) of the convex hull of a mask's pixel squares."""
    from scipy import ndimage

    rows, cols = np.nonzero(mask.crop & ~ndimage.binary_erosion(mask.crop))
    rows, cols = rows + mask.y0, cols + mask.x0
    points = np.concatenate([np.stack([rows + dy, cols + dx], 1) for dy in (0, 1) for dx in (0, 1)]).astype(np.float64)
    hull = _convex_hull(points)
    return points if hull is None else points[hull.vertices]


def _hull_size(points: np.ndarray) -> tuple[float, float]:
    """The area (px²) and perimeter (px) of the convex hull of ``points`` (float (N, 2)); 0, 0
    when they lie on a line."""
    hull = _convex_hull(points)
    # In the plane scipy's volume is the area, and its area the perimeter.
    return (0.0, 0.0) if hull is None else (float(hull.volume), float(hull.area))


def inscribed_radius(mask: np.ndarray) -> float:
    """The largest distance in px from a pixel of a boolean mask to the nearest pixel outside it
    (beyond the array's edges is outside): the radius of the largest disc inside it, plus
    half a pixel (a strip 3 px wide gives 2)."""
    from scipy import ndimage

    return float(ndimage.distance_transform_edt(np.pad(mask, 1)).max()) if mask.any() else 0.0


# A shape of its container's colour is a part, not a piece, when a drawn line runs round
# it: at this share of its edge pixels or more, a pixel within 2 px belongs to a line, a
# dark stroke thinner than LINE_WIDTH (px at 512) and darker than the shape by LINE_DARKER
# (mean of RGB, [0, 1]): a dinosaur's legs and head, which its outlines draw apart, against
# a house wall that a grey roof only tops (darker by 0.42) and a cat's cheek beside its eye
# (a dark shape, not a line).
LINE_SHARE = 0.4
LINE_DARKER = 0.5
LINE_WIDTH = 8.0


def outlined(mask: np.ndarray, colour: np.ndarray, image: np.ndarray) -> bool:
    """Whether a drawn line runs round ``mask`` (boolean (H, W)) of ``colour`` (RGB in
    [0, 1]) in ``image`` ((H, W, 3) in [0, 1]): ``LINE_SHARE``, ``LINE_DARKER`` and
    ``LINE_WIDTH``. A coarse level splits a thin line between the shapes on its two sides,
    so the line lies on the mask's edge, half in, half out: it is looked for within 2 px of
    the edge."""
    from scipy import ndimage

    rows, cols = np.nonzero(mask)
    if not len(rows):
        return False
    radius = max(1, int(round(LINE_WIDTH * length_scale(image) / 2)))
    margin = radius + 3
    y0, y1 = max(rows.min() - margin, 0), rows.max() + margin + 1
    x0, x1 = max(cols.min() - margin, 0), cols.max() + margin + 1
    inside = mask[y0:y1, x0:x1]
    dark = image[y0:y1, x0:x1].mean(-1) < float(np.mean(colour)) - LINE_DARKER
    disc = np.hypot(*np.mgrid[-radius:radius + 1, -radius:radius + 1]) <= radius
    line = dark & ~ndimage.binary_opening(dark, disc)  # what a disc LINE_WIDTH across does not fit in
    edge = inside & ~ndimage.binary_erosion(inside, np.ones((3, 3), bool), border_value=1)
    near = ndimage.binary_dilation(line, np.ones((5, 5), bool))
    return float(near[edge].mean()) >= LINE_SHARE


class LayerMasks(Stage):
    VERSION = 16  # 14: join_hidden; 15: a piece is told by the colour it shows; 16: opaque_parts
    LIBRARIES = ("numpy", "scipy")

    def __init__(self, duplicate_iou: float = 0.7, swallow_fraction: float = 0.5, inside_fraction: float = 0.5,
                 plain_background: float | None = None, background_share: float = 0.8,
                 same_colour: float | None = None, min_area: float = 0.0, rim_radius: float = 0.0,
                 behind_outline: float | None = None, join_hidden: bool = False):
        for name, value in (("plain_background", plain_background), ("same_colour", same_colour)):
            if value is not None and value <= 0:
                raise UserError(f"layer_masks.{name} must be > 0 (an RGB distance) or null, got {value!r}")
        self.same_colour = None if same_colour is None else float(same_colour)
        if min_area < 0:
            raise UserError(f"layer_masks.min_area must be >= 0 (px at 512), got {min_area!r}")
        self.min_area = float(min_area)
        if rim_radius < 0:
            raise UserError(f"layer_masks.rim_radius must be >= 0 (px at 512), got {rim_radius!r}")
        self.rim_radius = float(rim_radius)
        if behind_outline is not None and behind_outline < 0:
            raise UserError(f"layer_masks.behind_outline must be >= 0 (px at 512) or null, got {behind_outline!r}")
        self.behind_outline = None if behind_outline is None else float(behind_outline)
        self.join_hidden = check_flag(join_hidden, "layer_masks.join_hidden")
        self.plain_background = None if plain_background is None else float(plain_background)
        for name, value in (("duplicate_iou", duplicate_iou), ("swallow_fraction", swallow_fraction),
                            ("inside_fraction", inside_fraction), ("background_share", background_share)):
            if not 0 < value <= 1:
                raise UserError(f"layer_masks.{name} must be in (0, 1], got {value!r}")
        self.duplicate_iou = float(duplicate_iou)
        self.swallow_fraction = float(swallow_fraction)
        self.inside_fraction = float(inside_fraction)
        self.background_share = float(background_share)

    def place(self, candidate: BoxedMask, layers: list[list[BoxedMask]],
              backdrop_object: bool = False) -> tuple[int | None, BoxedMask | None]:
        """(the layer ``candidate`` joins, ``len(layers)`` = a new front layer, or None to drop
        it; the front-most mask it lies inside, None for none). ``backdrop_object``: the
        candidate is not the background whatever share of the canvas it covers, so it is
        never a duplicate of layer 0's full-canvas mask."""
        layer, container = 0, None
        while layer < len(layers):
            inside = False
            front_share = 0
            can_duplicate = not (backdrop_object and layer == 0)
            for other in layers[layer]:
                shared = candidate.intersection(other)
                if shared == 0:
                    continue
                union = candidate.area + other.area - shared
                if can_duplicate and shared / union > self.duplicate_iou:
                    return None, None
                if shared / other.area >= self.swallow_fraction and candidate.area > other.area:
                    return None, None
                if shared / candidate.area >= self.inside_fraction and candidate.area < other.area:
                    inside = True
                    if shared > front_share:
                        front_share, container = shared, other
            if not inside:
                return layer, container
            layer += 1
        return layer, container

    def opaque_parts(self, stack: np.ndarray, levels: np.ndarray, plain: np.ndarray, opaque: np.ndarray,
                     least: float, rim: float) -> tuple[np.ndarray, np.ndarray]:
        """The masks (boolean (M, H, W)) and their levels, each mask that lies mostly on the
        plain background replaced by its pieces in ``opaque`` (boolean (H, W): the pixels of
        a transparent input that only their alpha keeps out of the plain background) of at
        least ``least`` px and not thinner than ``rim`` px. Those are the opaque shapes of
        the background's colour that the segmenter, which sees colour alone, took into the
        background's region (a barber pole's white stripes between its red ones): left in
        it, they would be left out with it and never drawn. Each piece stands where the
        mask stood, in its level."""
        masks, kept_levels, changed = [], [], False
        for mask, level in zip(stack, levels):
            area = np.count_nonzero(mask)
            if not area or np.count_nonzero(mask & plain) < self.background_share * area:
                masks.append(mask)
                kept_levels.append(level)
                continue
            changed = True
            for piece in _pieces(mask & opaque):
                crop = BoxedMask.of(piece)
                if crop.area >= max(least, 1) and inscribed_radius(crop.crop) >= rim:
                    masks.append(piece)
                    kept_levels.append(level)
        if not changed:
            return stack, levels
        return (np.stack(masks) if masks else stack[:0]), np.array(kept_levels, levels.dtype)

    @staticmethod
    def shown_colours(kept: list[np.ndarray], layer: list[int], image: np.ndarray) -> list[np.ndarray]:
        """The colour each placed mask (``kept``, back to front, in ``layer``) shows: the median
        of ``image`` ((H, W, 3) in [0, 1]) over its pixels that no mask of a later layer
        covers, or over all its pixels when it shows under ``MIN_SHOWN`` of them (the colour
        its path will take, as ``stages.color`` has it). What a mask shows, not its own
        median: a silhouette is mostly the part that fills it (a sheep's wool), and shows
        only its outline."""
        colours: list = [None] * len(kept)
        in_front = np.zeros(kept[0].shape, bool)
        for value in sorted(set(layer), reverse=True):
            members = [k for k, v in enumerate(layer) if v == value]
            for k in members:
                shown = kept[k] & ~in_front
                seen = shown if np.count_nonzero(shown) >= MIN_SHOWN * np.count_nonzero(kept[k]) else kept[k]
                colours[k] = np.median(image[seen], axis=0)
            for k in members:
                in_front |= kept[k]
        return colours

    def pieces(self, kept: list[np.ndarray], colours: list[np.ndarray], container: list[int],
               image: np.ndarray) -> set[int]:
        """The placed masks that are pieces of their container (``kept``: the placed masks back
        to front, ``colours``: what each shows (``shown_colours``), ``container[k]``: the index
        of the front-most mask mask k lies inside, -1 for none): within it (``PIECE_INSIDE``
        of their area), showing a colour within ``same_colour`` of the colour the container
        shows (so a sheep's stray curls, the wool's colour in front of a silhouette that
        shows its outline, are parts, not pieces). What the mask shows, not its own median:
        flat masks have their holes filled, and a white envelope drawn on a black sign is
        mostly the black triangles inside it. A mask that a drawn line runs round in ``image``
        ((H, W, 3) in [0, 1]; ``outlined``) is a part whatever its colour: line art
        draws its parts apart with lines, and a coarse level, which absorbs the lines, holds
        them as one grey body (a dinosaur's legs and head)."""
        found = set()
        for k, outer in enumerate(container):
            if outer < 0:
                continue
            mask = kept[k]
            if np.count_nonzero(mask & kept[outer]) < PIECE_INSIDE * np.count_nonzero(mask):
                continue
            if np.linalg.norm(colours[k] - colours[outer]) <= self.same_colour \
                    and not outlined(mask, colours[k], image):
                found.add(k)
        return found

    def rims(self, kept: list[np.ndarray], colours: list[np.ndarray], image: np.ndarray, radius: float,
             skip: set[int]) -> dict[int, int]:
        """The placed masks that are the rim of another (``kept``, ``colours`` as for
        ``pieces``; masks in ``skip`` take no part): thinner than ``radius`` px (``inscribed_radius``),
        with their median colour within ``same_colour`` of what a mask that is not thin shows,
        a mask they overlap or touch (8-connected), and that the masks drawn between the two
        cover no more than ``1 - PIECE_INSIDE`` of (grown by the rim, that mask draws what the
        rim drew). Returns {rim: the mask it belongs to, the one of those it shares most
        pixels and border with}. A finer level draws a shape's true edge where a coarser
        one, simplified, drew it a pixel or two inside: that strip is the shape's own edge,
        not a part. Left as a mask it takes a structure path, and a click on the shape
        selects it without its edge (recoloured, an outline of the old colour)."""
        from scipy import ndimage

        boxed = [BoxedMask.of(mask) for mask in kept]
        thin = [k not in skip and 0 < box.area and inscribed_radius(box.crop) < radius for k, box in enumerate(boxed)]
        found = {}
        for k in np.flatnonzero(thin):
            box = boxed[k]
            y0, x0 = max(box.y0 - 1, 0), max(box.x0 - 1, 0)
            y1, x1 = box.y0 + box.crop.shape[0] + 1, box.x0 + box.crop.shape[1] + 1
            near = ndimage.binary_dilation(kept[k][y0:y1, x0:x1], np.ones((3, 3), bool))
            rim = kept[k][y0:y1, x0:x1]
            colour = np.median(image[kept[k]], axis=0)
            best, contact = None, 0
            for j, other in enumerate(kept):
                if j == k or j in skip or thin[j]:
                    continue
                touching = np.count_nonzero(near & other[y0:y1, x0:x1])
                if touching <= contact or np.linalg.norm(colour - colours[j]) > self.same_colour:
                    continue
                # Moved to the drawing position of mask j, the rim's pixels change where a
                # mask drawn between the two covers them.
                between = np.zeros_like(rim)
                for m in range(min(j, k) + 1, max(j, k)):
                    if m not in skip:
                        between |= kept[m][y0:y1, x0:x1] & rim
                if np.count_nonzero(between) <= (1 - PIECE_INSIDE) * box.area:
                    best, contact = j, touching
            if best is not None:
                found[int(k)] = best
        return found

    @staticmethod
    def outline_parts(kept: list[np.ndarray], container: list[int], skip: set[int], margin: float) -> dict[int, np.ndarray]:
        """What the containers keep of themselves behind the parts on their outline.

        ``kept``: the placed masks back to front; ``container[k]``: the index of the
        front-most mask mask k lies inside, -1 for none; masks in ``skip`` take no part;
        ``margin``: px a container still reaches behind such a part. A part on its
        container's outline (``OUTLINE_SHARE`` of its edge pixels next to pixels outside the
        container: a roof on a house's silhouette, an ear's bracket) is cut out of the
        container but for ``margin`` px along their shared edge. A coarse level filled a
        silhouette in with its neighbours; completed behind such a part, the container's path is
        that silhouette, not the shape its visible pixels are (the wall), and reaches into
        the part's object. Parts inside the container (an eye in a face) leave it whole: what
        it hides behind them is what layers complete; so do parts under ``PART_SHARE`` of it
        and parts that would cut it in pieces. A container left under
        ``MIN_REMAINDER`` of its pixels stays as it was (it was the sum of its parts). Returns
        {container index: its new mask}.
        """
        from scipy import ndimage

        cross = ndimage.generate_binary_structure(2, 1)
        cuts: dict[int, np.ndarray] = {}
        whole_pieces: dict[int, int] = {}
        for k, outer in enumerate(container):
            if outer < 0 or k in skip or outer in skip:
                continue
            part, whole = kept[k], kept[outer]
            if np.count_nonzero(part) < PART_SHARE * np.count_nonzero(whole):
                continue  # a highlight on the edge, not a neighbouring object that a coarse level merged in
            edge = part & ~ndimage.binary_erosion(part, cross, border_value=1)
            beside = edge & ndimage.binary_dilation(~whole, cross)
            if not edge.any() or np.count_nonzero(beside) < OUTLINE_SHARE * np.count_nonzero(edge):
                continue
            # The part less a band of ``margin`` px along the rest of the container, so that
            # the two paths overlap there and no crack opens between them.
            rest = whole & ~part
            far = ndimage.distance_transform_edt(~rest) > max(margin, 0.5)
            cut = cuts.get(outer, np.zeros_like(whole)) | (part & far)
            # A part that the cut would break its container apart with crosses it (the bars
            # across a mouth): it is drawn over the container, which stays whole under it.
            if outer not in whole_pieces:
                whole_pieces[outer] = len(_pieces(whole))
            if len(_pieces(whole & ~cut)) <= whole_pieces[outer]:
                cuts[outer] = cut
        trimmed = {}
        for outer, cut in cuts.items():
            # What the cut leaves of the container, less the crumbs it leaves between two parts.
            pieces = _pieces(kept[outer] & ~cut)
            remainder = np.any(pieces, axis=0) if pieces else np.zeros_like(cut)
            if np.count_nonzero(remainder) >= MIN_REMAINDER * np.count_nonzero(kept[outer]):
                trimmed[outer] = remainder
        return trimmed

    def completions(self, masks: np.ndarray, image: np.ndarray, plain: np.ndarray) -> list[np.ndarray]:
        """The shapes completed behind what cuts them apart: boolean (H, W) masks, each the
        convex hull of two or more of ``masks`` (boolean (M, H, W): one level's, largest
        first) whose own colours (the median of ``image``, (H, W, 3) in [0, 1], over their
        pixels that no smaller mask holds) lie within ``same_colour`` of the largest one's,
        none of them inside another (a mask's holes are in it). A piece joins when the hull
        of the joined pieces adds at most ``HIDDEN_ADDED`` of the pixels they hold, at most
        ``HIDDEN_UNCOVERED`` of them on ``plain`` (the plain background) or on no mask, and
        every other mask it covers lies at least ``HIDDEN_INSIDE`` inside it and holds less
        than half of each piece (a shape in front of the pieces, not one around them).
        Pieces under ``PART_SHARE`` of what is joined (a highlight) or ``JOIN_MIN_SHARE`` of
        the canvas do not join."""
        from skimage.morphology import convex_hull_image

        if len(masks) < 2:
            return []
        areas = masks.reshape(len(masks), -1).sum(1)
        by_size = np.argsort(-areas, kind="stable")
        # Each pixel's smallest mask (a level's masks hold the holes they enclose), but for
        # the masks of the plain background: their pixels off it (an anti-aliased rim, or all
        # of the canvas, the holes filled) are on no mask.
        backdrop = [np.count_nonzero(m & plain) >= self.background_share * a for m, a in zip(masks, areas)]
        owner = np.full(masks.shape[1:], -1)
        for k in by_size:
            if not backdrop[k]:
                owner[masks[k]] = k
        # A mask's own colour, not its holes': a jar's grey frame round its white panels.
        colours = []
        for k, (mask, area) in enumerate(zip(masks, areas)):
            own = owner == k
            colours.append(np.median(image[own] if own.any() else image[mask], axis=0) if area else None)
        # Pieces to join are shapes of their own: a pattern's many small tiles are not, and
        # each pair would cost a hull.
        large = [not backdrop[k] and areas[k] >= JOIN_MIN_SHARE * plain.size for k in range(len(masks))]
        boxed = {k: BoxedMask.of(masks[k]) for k in np.flatnonzero(large)}
        corners = {k: _hull_points(box) for k, box in boxed.items()}
        joined: set[int] = set()
        result = []
        for seed in by_size:
            if seed in joined or not large[seed]:
                continue
            group = [int(seed)]
            union, held = masks[seed].copy(), int(areas[seed])
            alike = [int(j) for j in by_size if j != seed and j not in joined and large[j]
                     and np.linalg.norm(colours[j] - colours[seed]) <= self.same_colour]
            grown = True
            while grown:
                grown = False
                for j in alike:
                    if j in group or areas[j] < PART_SHARE * held or (any(boxed[j].intersection(boxed[k]) for k in group)
                                                                      and np.count_nonzero(masks[j] & union) >= 0.5 * min(areas[j], held)):
                        continue  # a highlight, a hole of the pieces or a mask round them: nothing cut apart
                    # The hull of the pixel squares is larger than the raster hull by about
                    # half its perimeter: less a whole perimeter, it is too large for sure.
                    area, perimeter = _hull_size(np.concatenate([corners[k] for k in group + [j]]))
                    if area - perimeter > (1 + HIDDEN_ADDED) * (held + areas[j]):
                        continue  # most pairs end here, with no raster
                    candidate = union | masks[j]
                    if self._hides(candidate, owner, masks, areas, set(alike) | set(group), group + [j], plain):
                        group.append(j)
                        union, held, grown = candidate, int(np.count_nonzero(candidate)), True
            if len(group) > 1:
                joined.update(group)
                result.append(convex_hull_image(union))
        return result

    @staticmethod
    def _hides(pieces: np.ndarray, owner: np.ndarray, masks: np.ndarray, areas: np.ndarray, alike: set[int],
               group: list[int], plain: np.ndarray) -> bool:
        """Whether the convex hull of ``pieces`` (the union of ``masks[group]``) completes
        them behind shapes in front of them (the rule of ``completions``; ``owner``: the
        smallest mask of each pixel, -1 for none; ``areas``: the masks' pixel counts;
        ``plain``: the plain background's pixels). Worked out in the pieces' bounding box,
        which holds their hull."""
        from skimage.morphology import convex_hull_image

        boxed = BoxedMask.of(pieces)
        box = np.s_[boxed.y0:boxed.y0 + boxed.crop.shape[0], boxed.x0:boxed.x0 + boxed.crop.shape[1]]
        hull, pieces = convex_hull_image(boxed.crop), boxed.crop
        gap = hull & ~pieces
        added = np.count_nonzero(gap)
        if added > HIDDEN_ADDED * np.count_nonzero(pieces):
            return False
        # The plain background counts as uncovered: hidden there would be a notch filled in
        # (a crescent's hull); the hull of anti-aliased pixels adds a few of it.
        covering = np.where(plain[box][gap], -1, owner[box][gap])
        if np.count_nonzero(covering < 0) > HIDDEN_UNCOVERED * added:
            return False
        hidden = [k for k in np.unique(covering[covering >= 0]) if k not in alike]
        # A mask holding half a piece or more lies around the pieces (a jar's frame round its
        # two panels, the holes filled), not in front of them.
        return all(np.count_nonzero(hull & masks[k][box]) >= HIDDEN_INSIDE * areas[k]
                   and all(np.count_nonzero(masks[k][box] & masks[j][box]) < 0.5 * areas[j] for j in group)
                   for k in hidden)

    def run(self, masks: dict, image: dict | None = None) -> dict:
        stack = load_masks(masks)
        levels = masks["mask_level"]
        height, width = stack.shape[1:]
        plain = np.zeros((height, width), bool)
        opaque = None  # what only alpha keeps out of the plain background
        if self.plain_background is not None and image is not None:
            from stages.images import plain_background

            plain = plain_background(image["image"], self.plain_background, alpha=image.get("alpha"))
            if image.get("alpha") is not None:
                opaque = plain_background(image["image"], self.plain_background) & ~plain
        if self.join_hidden and self.same_colour is not None and image is not None and len(stack) \
                and is_flat(image["image"]):
            coarsest = levels == levels[0]
            extra = self.completions(stack[coarsest], image["image"], plain)
            if extra:
                log.info("%d shape(s) completed behind what cuts them apart", len(extra))
                stack = np.concatenate([np.stack(extra), stack])
                levels = np.concatenate([np.full(len(extra), levels[0]), levels])
        least = self.min_area * length_scale(plain) ** 2
        rim = self.rim_radius * length_scale(plain)
        if opaque is not None and opaque.any():
            stack, levels = self.opaque_parts(stack, levels, plain, opaque, least, rim)
        background = BoxedMask.of(np.ones((height, width), bool))
        layers: list[list[BoxedMask]] = [[background]]
        members: list[list[int]] = [[-1]]
        placed: dict[int, int] = {}  # id(placed mask) -> its index in the stack
        inside_of: dict[int, int] = {}  # stack index -> the stack index of the front-most mask it lies inside, -1 for none
        for index in range(len(stack)):
            mask = stack[index]
            on_background = np.count_nonzero(mask & plain)
            if on_background >= self.background_share * np.count_nonzero(mask):
                continue
            if on_background:
                # What a mask takes of the plain background (a notch or a gap between two
                # parts that a coarse level filled in) is drawn by the background path: a
                # shape that covered it would need a patch of background colour in front.
                mask = mask & ~plain
                stack[index] = mask
            candidate = BoxedMask.of(mask)
            if candidate.area == 0 or (on_background and candidate.area < least):
                continue
            if on_background and len(_pieces(candidate.crop)) > 1:
                # Cut apart by the plain background: the shapes a coarse region held together
                # through it (the background's own region with the holes it enclosed filled:
                # a sun's disc and the rays that do not reach the border). As one mask they
                # would be one path for a click, the same shapes the level's own masks are.
                continue
            if rim and on_background >= candidate.area and inscribed_radius(candidate.crop) < rim:
                continue
            # On a plain background the background path draws the plain background, and a mask
            # that is not mostly on it is an object, however much of the canvas it covers (a
            # face filling 78 % of an emoji's canvas): as the duplicate of the full-canvas
            # mask it would be dropped, and the structure would have no face.
            layer, container = self.place(candidate, layers, backdrop_object=bool(plain.any()))
            if layer is None:
                continue
            inside_of[index] = -1 if container is None or container is background else placed[id(container)]
            if layer == len(layers):
                layers.append([])
                members.append([])
            layers[layer].append(candidate)
            members[layer].append(index)
            placed[id(candidate)] = index

        order = [(layer, index) for layer, indices in enumerate(members) for index in indices if index >= 0]
        if self.same_colour is not None and image is not None and order and is_flat(image["image"]):
            position = {index: k for k, (_, index) in enumerate(order)}
            # Views into the stack: a rim joined to its shape below is in the shape's mask here too.
            placed_masks = [stack[index] for _, index in order]
            container = [position.get(inside_of[index], -1) for _, index in order]
            colours = self.shown_colours(placed_masks, [layer for layer, _ in order], image["image"])
            drop = self.pieces(placed_masks, colours, container, image["image"])
            if rim:
                for k, owner in self.rims(placed_masks, colours, image["image"], rim, drop).items():
                    stack[order[owner][1]] |= stack[order[k][1]]
                    drop.add(k)
            if self.behind_outline is not None:
                for k, remainder in self.outline_parts(placed_masks, container, drop,
                                                       self.behind_outline * length_scale(plain)).items():
                    stack[order[k][1]] = remainder
            order = [entry for k, entry in enumerate(order) if k not in drop]
        kept = [np.ones((height, width), bool)] + [stack[index] for _, index in order]
        return {
            "masks": pack(np.stack(kept)),
            "mask_layer": np.array([0] + [layer for layer, _ in order], np.int64),
            "mask_level": np.array([BACKGROUND_LEVEL] + [int(levels[index]) for _, index in order], np.int64),
            "canvas": [width, height],
        }

    def report(self, artifact: dict, run_dir: Path) -> dict:
        layer = artifact["mask_layer"]
        return {"layered_masks": int(len(layer)), "layered_layers": int(layer.max()) + 1}


def select_structure(layers: dict, budget: int) -> tuple[np.ndarray, np.ndarray]:
    """The structure budget: the background and the ``budget - 1`` largest other masks.

    Returns (indices into the layered masks, back-to-front order kept; their layers
    renumbered so that no layer is empty).
    """
    masks = np.asarray(layers["masks"])
    width = layers["canvas"][0]
    areas = np.unpackbits(masks, axis=-1, count=width).reshape(len(masks), -1).sum(1)
    others = np.arange(1, len(masks))
    chosen = others[np.lexsort((others, -areas[others]))][: max(0, budget - 1)]
    indices = np.concatenate([[0], np.sort(chosen)]).astype(np.int64)
    old = np.asarray(layers["mask_layer"])[indices]
    renumbered = np.searchsorted(np.unique(old), old)
    return indices, renumbered.astype(np.int64)

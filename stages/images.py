"""Image helpers shared by the stages (float RGB in [0, 1] throughout)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

REFERENCE_SIZE = 512  # the paper's canvas; lengths in config are given for it


def length_scale(image: np.ndarray) -> float:
    """Factor that turns a length given for a 512 px canvas into this image's pixels."""
    return max(image.shape[:2]) / REFERENCE_SIZE


def check_filter(radius: float | None, radius_photo: float | None, stage: str) -> tuple[float | None, float | None]:
    """A stage's ``filter_radius`` and ``filter_radius_photo`` as floats or None; raises
    ``UserError`` (naming ``stage``) for one that is not positive."""
    from pipeline import UserError

    if any(value is not None and not value > 0 for value in (radius, radius_photo)):
        raise UserError(f"{stage}.filter_radius and filter_radius_photo must be > 0 px (or null), "
                        f"got {radius!r} and {radius_photo!r}")
    return tuple(None if value is None else float(value) for value in (radius, radius_photo))


def prefilter_for(image: np.ndarray, radius: float | None, radius_photo: float | None, side: int | None = None):
    """The rasterizer's prefilter (``vector.raster.prefilter``) for an optimisation on
    ``image`` (RGB in [0, 1]): ``radius`` px of the canvas (None: the rasterizer's own
    ``FILTER_RADIUS``) on flat artwork, whose exact edges a viewer draws about that sharp;
    on a photo ``radius_photo`` px from a 512 px canvas up, scaled with the canvas's long
    side (``side`` px, default the image's) below 512, and never narrower than ``radius``.

    A photo's edges are soft: at 512 px a band of 1.2 px gave paths more to follow than
    0.6 (its SVG drew 0.86-0.95x the MSE), where at 256 px 0.6 is as good as any. At
    1024 px, 2.4 px drew worse than 1.2 (astronaut 0.00604 against 0.00512) in 1.6x the time."""
    from stages.segment import flat_or
    from vector.raster import FILTER_RADIUS, prefilter

    radius = FILTER_RADIUS if radius is None else radius
    side = max(image.shape[:2]) if side is None else side
    photo = radius if radius_photo is None else max(radius, radius_photo * min(side / REFERENCE_SIZE, 1.0))
    # Whether the image is flat matters only where the two differ (above 256 px by default).
    return prefilter(radius if photo == radius else flat_or(image, photo, radius))


def save_png(image: np.ndarray, path: Path) -> None:
    """Write a float RGB(A) image in [0, 1] as an 8-bit PNG, creating folders."""
    path.parent.mkdir(parents=True, exist_ok=True)
    array = np.clip(np.asarray(image, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    Image.fromarray(array).save(path)


def total_variation(image: np.ndarray) -> float:
    """Mean absolute difference between neighbouring pixels (all channels)."""
    image = np.asarray(image, dtype=np.float64)
    return float(np.abs(np.diff(image, axis=0)).mean() + np.abs(np.diff(image, axis=1)).mean())


# RGB distance within which a colour is the background's own shade whatever area it covers
# (a gradient of a few 8-bit steps); beyond it, a flat patch within the tolerance is a shape.
SAME_SHADE = 0.04


def plain_background(image: np.ndarray, tolerance: float, min_border_share: float = 0.5,
                     alpha: np.ndarray | None = None) -> np.ndarray:
    """The plain background of an (H, W, 3) image in [0, 1], boolean (H, W): the pixels
    4-connected to the canvas border through pixels within ``tolerance`` (RGB distance) of
    the background's colour, but for flat patches of another colour (at least 3 x 3 px of
    one 8-bit colour, farther than ``SAME_SHADE`` from it). On flat artwork whose four
    corners share a colour (within ``SAME_SHADE``), that is the background's colour;
    otherwise the border's commonest colour is, and the plain background is empty when that
    colour holds less than ``min_border_share`` of the border pixels (a photo whose objects
    run off the edges).

    ``alpha`` ((H, W) in [0, 1], a transparent input's: ``stages.load``): only its clear
    pixels (alpha under a half) can be background, and an area of them that shapes
    enclose is background too when it holds a 3 x 3 block of fully clear pixels; the
    background's colour is what its fully clear pixels show. An opaque shape of the
    background's colour along the border (a white dress at an emoji's bottom edge) is an
    object: as background it was never drawn, and the transparent SVG showed whatever it
    was placed on there. A clear pixel of another colour (the fringe of a dark outline,
    composited over white) stays out of it as before: Stage II mends it."""
    from scipy import ndimage

    from stages.segment import colour_codes, is_flat

    frame = np.concatenate([image[0], image[-1], image[1:-1, 0], image[1:-1, -1]])
    corners = image[[0, 0, -1, -1], [0, -1, 0, -1]].astype(np.float64)
    empty = None if alpha is None else alpha < 0.01
    if empty is not None and empty.any():
        # A transparent input's background is the colour it was composited over, what its
        # fully clear pixels show, wherever its shapes meet the border (a tram running from
        # edge to edge under a grey wire across the top).
        common, min_border_share = np.median(image[empty], axis=0), 0.0
    elif np.linalg.norm(corners - corners[0], axis=-1).max() <= SAME_SHADE and is_flat(image):
        # Flat artwork shows its background in all four corners, even where a shape runs
        # along most of the border (a button's rounded square): that shape is an object.
        common, min_border_share = corners.mean(0), 0.0
    else:
        codes = np.round(frame * 31).astype(np.int64) @ np.array([1024, 32, 1])  # 5 bits a channel
        values, counts = np.unique(codes, return_counts=True)
        common = frame[codes == values[int(np.argmax(counts))]].mean(0)
    distance = np.linalg.norm(image - common, axis=-1)
    close = distance <= tolerance
    # The tolerance is for the anti-aliased ramp along the objects' edges, a pixel or two
    # wide. A shape of one flat colour within it (a pale wing drawn half transparent on white,
    # a white of #F5F8FA on #FFFFFF) is an object: a pixel of a 3 x 3 block of one exact
    # colour farther than SAME_SHADE from the background's is not background.
    shades = close & (distance > SAME_SHADE)
    if shades.any():
        colour = colour_codes(image)
        centres = shades & (ndimage.maximum_filter(colour, 3) == ndimage.minimum_filter(colour, 3))
        close &= ~ndimage.binary_dilation(centres, np.ones((3, 3), bool))
    if alpha is not None:
        close &= alpha < 0.5
    if close[0].sum() + close[-1].sum() + close[1:-1, 0].sum() + close[1:-1, -1].sum() < min_border_share * len(frame):
        return np.zeros(image.shape[:2], bool)
    background = _border_connected(close)
    if alpha is not None:
        # Alpha says what colour can only guess: a clear area that shapes enclose (the gap
        # between a sail, its mast and its rope, a ring's hole) is background as much as one
        # open to the border. Drawn as a white shape, it hides the page the SVG is placed on.
        # It must hold a 3 x 3 block of fully clear pixels: not an anti-aliased seam.
        blocks = ndimage.binary_erosion(empty, np.ones((3, 3), bool))
        labels, _ = ndimage.label(close & ~background)
        background |= np.isin(labels, np.unique(labels[blocks & (labels > 0)]))
    return background


def _border_connected(mask: np.ndarray) -> np.ndarray:
    """The pixels of boolean (H, W) ``mask`` 4-connected through it to the canvas border."""
    from scipy import ndimage

    labels, _ = ndimage.label(mask)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return np.isin(labels, border[border > 0])


def mostly_inside(masks: np.ndarray, region: np.ndarray) -> np.ndarray:
    """For boolean masks (P, H, W), which (bool (P,)) are non-empty and have at least half
    of their pixels in ``region`` (H, W)."""
    flat = masks.reshape(len(masks), -1)
    areas = flat.sum(1)
    return (areas > 0) & ((flat & region.reshape(-1)).sum(1) >= 0.5 * areas)


def draws_background_again(fills: np.ndarray, masks: np.ndarray, plain: np.ndarray, colour: np.ndarray,
                           tolerance: float) -> np.ndarray:
    """Which paths (``fills`` (P, >= 3), RGB in [0, 1]; boolean coverage ``masks`` (P, H, W))
    draw the plain background ``plain`` (H, W) again: of its colour ``colour`` (RGB) within
    ``tolerance`` (RGB distance) and lying mostly on it (``mostly_inside``). Bool (P,)."""
    near = np.linalg.norm(np.asarray(fills, np.float64)[:, :3] - colour, axis=1) <= tolerance
    return near & mostly_inside(masks, plain)

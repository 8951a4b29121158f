"""Edits over layered scenes: select an object, recolour it, cut levels of detail.

An *object* is a structure path and the paths in front of it that lie at least ``inside``
(85 %, the VeC containment rule) of their own area inside it, less the objects nested in it:
a structure path in front, inside it, of another colour (an eye in a face) is an object of
its own, with the paths inside it. A structure path of the anchor's own colour (within
``SAME_COLOUR``) inside it is a piece of it (a body that a finer level cut in two), not a
nested object; so is a smaller structure path of its colour *beside* it, with the paths
inside that (``BESIDE`` of the edge it shows touches what the object shows: a sliver that a
finer level cut off a body's edge), though a click on the sliver selects the sliver alone.
``nested=True`` keeps the nested objects in (the face with its eyes); ``same_fill`` adds
the objects of every other structure path of the anchor's colour (a drawing's two ears or
four spots, which its source often draws as one element). Colours are shifted in Oklab's
polar form (OKLCh: lightness, chroma, hue), where a hue rotation keeps each colour's
perceived lightness, so texture and shading survive a recolour.
"""
from __future__ import annotations

import functools

import numpy as np
import torch

from vector.raster import scene_masks
from vector.scene import Scene

INSIDE = 0.85
SAME_COLOUR = 0.1  # RGB distance
BESIDE = 0.3  # share of a shape's shown edge that touches an object it is a piece of


def path_at(scene: Scene, x: float, y: float, masks: np.ndarray | None = None, role: str | None = "structure") -> int:
    """Index of the front-most path (of ``role``, None = any) covering pixel (x, y); -1 if none."""
    column, row = int(np.floor(x)), int(np.floor(y))
    if not (0 <= column < scene.width and 0 <= row < scene.height):
        raise ValueError(f"point ({x:g}, {y:g}) is outside the {scene.width}x{scene.height} canvas")
    masks = scene_masks(scene) if masks is None else masks
    for index in range(len(scene) - 1, -1, -1):
        if masks[index, row, column] and (role is None or scene.paths[index].role == role):
            return index
    return -1


def object_at(scene: Scene, x: float, y: float, masks: np.ndarray | None = None, inside: float = INSIDE,
              nested: bool = False, select=None) -> list[int]:
    """The object of the path that pixel (x, y) shows: the object anchored at the front-most
    structure path there when that path or one of its object's paths is what shows; else (a
    detail straddling the object's border shows there, or the scene has no structure paths:
    other tools' SVGs) the object anchored at the front-most path of any role. [] where no
    path covers the point. ``select``: a ``selector`` of the scene (with the same ``inside``
    and ``nested``), for a caller that asks at many points."""
    masks = scene_masks(scene) if masks is None else masks
    front = path_at(scene, x, y, masks=masks, role=None)
    anchor = path_at(scene, x, y, masks=masks)
    select = selector(scene, inside, masks, nested) if select is None else select
    return _shown_object(front, anchor, select)


def _shown_object(front: int, anchor: int, select) -> list[int]:
    """The rule of ``object_at`` for a pixel whose front-most path is ``front`` and
    front-most structure path ``anchor`` (-1: none); ``select(index)`` gives the object
    anchored at a path."""
    if front < 0:
        return []
    if anchor >= 0:
        chosen = select(anchor)
        if front in chosen:
            return chosen
    return select(front)


def selector(scene: Scene, inside: float = INSIDE, masks: np.ndarray | None = None, nested: bool = False,
             front: np.ndarray | None = None):
    """``select_object`` for ``scene`` as a function of the anchor's index alone, each
    anchor's object found once however often it is asked for (the lists returned are shared:
    do not change them). ``front``: ``front_most(masks)``, when the caller has it."""
    masks = scene_masks(scene) if masks is None else masks
    shown = front_most(masks) if front is None else front
    return functools.lru_cache(maxsize=None)(lambda index: select_object(scene, index, inside, masks, nested, shown))


def object_map(scene: Scene, masks: np.ndarray | None = None, inside: float = INSIDE,
               select=None, front: np.ndarray | None = None) -> tuple[np.ndarray, list[list[int]]]:
    """What ``object_at`` gives at every pixel at once: (labels (H, W) int32, the index of
    the pixel's object in ``objects`` or -1 where no path covers it; ``objects``, each a
    list of path indices, back to front). Each object is selected once, however many
    pixels show it; ``select``: a ``selector`` of the scene to share with other calls;
    ``front``: ``front_most(masks)``, when the caller has it."""
    masks = scene_masks(scene) if masks is None else masks
    height, width = masks.shape[1:] if len(masks) else (scene.height, scene.width)
    labels = np.full((height, width), -1, np.int32)
    if not len(masks):
        return labels, []

    front = front_most(masks) if front is None else front
    anchor = front_most(masks, np.array([path.role == "structure" for path in scene.paths]))
    select = selector(scene, inside, masks, front=front) if select is None else select
    objects: dict[tuple, int] = {}  # each object (its path indices) -> its label
    pairs, where = np.unique(np.stack([front.ravel(), anchor.ravel()], 1), axis=0, return_inverse=True)
    ids = np.full(len(pairs), -1, np.int32)
    for pair, (shown, behind) in enumerate(pairs):
        chosen = _shown_object(int(shown), int(behind), select)
        if chosen:
            ids[pair] = objects.setdefault(tuple(chosen), len(objects))
    labels[:] = ids[where.reshape(-1)].reshape(height, width)
    return labels, [list(chosen) for chosen in objects]


def front_most(masks: np.ndarray, which: np.ndarray | None = None) -> np.ndarray:
    """The index of the front-most path among ``which`` (boolean (P,), None: all) covering
    each pixel of the boolean (P, H, W) ``masks``: (H, W) int, -1 where none does."""
    index = np.arange(len(masks)) if which is None else np.flatnonzero(which)
    if not len(index):
        return np.full(masks.shape[1:], -1)
    covered = masks[index]
    return np.where(covered.any(0), index[len(index) - 1 - np.argmax(covered[::-1], axis=0)], -1)


def select_object(scene: Scene, anchor: int, inside: float = INSIDE, masks: np.ndarray | None = None,
                  nested: bool = False, front: np.ndarray | None = None) -> list[int]:
    """Indices of the object anchored at path ``anchor``, back to front: it and every path in
    front of it lying at least ``inside`` of its area within the anchor's coverage, except
    (unless ``nested``) the structure paths of another colour there and what lies inside them;
    with the objects of the smaller structure paths of its colour beside it (``BESIDE``).
    ``front``: ``front_most(masks)``, when the caller has it."""
    masks = scene_masks(scene) if masks is None else masks
    chosen = _contained(scene, anchor, inside, masks, nested)
    if scene.paths[anchor].role != "structure":
        return chosen
    front = front_most(masks) if front is None else front
    return _with_pieces_beside(scene, chosen, masks, front, lambda index: _contained(scene, index, inside, masks, nested))


def _with_pieces_beside(scene: Scene, chosen: list[int], masks: np.ndarray, front: np.ndarray, select) -> list[int]:
    """``chosen`` with the objects (``select(index)``) of every structure path of its
    anchor's colour, smaller than the anchor, whose shown pixels touch (4-neighbours) the
    pixels the object shows on at least ``BESIDE`` of their edge; until none is left, so a
    piece beside a piece joins too. Back to front."""
    from scipy import ndimage

    anchor = chosen[0]
    colour, area = scene.paths[anchor].fill[:3], masks[anchor].sum()
    candidates = [index for index, path in enumerate(scene.paths)
                  if index not in chosen and path.role == "structure" and masks[index].sum() < area
                  and float(torch.linalg.vector_norm(path.fill[:3] - colour)) <= SAME_COLOUR]
    found = set(chosen)
    boxes = {index: _box(masks[index]) for index in candidates}
    while candidates:
        reach = ndimage.binary_dilation(np.isin(front, list(found)))
        joined = []
        for index in candidates:
            shown = front[boxes[index]] == index
            edge = shown & ~ndimage.binary_erosion(shown)
            if edge.any() and (edge & reach[boxes[index]]).sum() >= BESIDE * edge.sum():
                joined.append(index)
        if not joined:
            break
        for index in joined:
            found.update(select(index))
        candidates = [index for index in candidates if index not in found]
    return sorted(found)


def _box(mask: np.ndarray) -> tuple[slice, slice]:
    """The bounding box of a boolean (H, W) mask with a pixel to spare on each side (clipped
    to the canvas), so that an erosion inside it sees the mask's whole edge."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return slice(0, 0), slice(0, 0)
    return slice(max(rows[0] - 1, 0), rows[-1] + 2), slice(max(cols[0] - 1, 0), cols[-1] + 2)


def _contained(scene: Scene, anchor: int, inside: float, masks: np.ndarray, nested: bool) -> list[int]:
    """``select_object`` without the pieces beside the anchor."""
    region = masks[anchor]
    colour = scene.paths[anchor].fill[:3]
    chosen, inner = [anchor], []  # inner: the nested objects' structure paths
    for index in range(anchor + 1, len(scene)):
        area = masks[index].sum()
        if not area or (masks[index] & region).sum() < inside * area:
            continue
        path = scene.paths[index]
        if any((masks[index] & masks[k]).sum() >= inside * area for k in inner):
            continue  # part of a nested object
        if not nested and path.role == "structure" and float(torch.linalg.vector_norm(path.fill[:3] - colour)) > SAME_COLOUR:
            inner.append(index)
        else:
            chosen.append(index)
    return chosen


def same_fill(scene: Scene, chosen: list[int], inside: float = INSIDE, masks: np.ndarray | None = None,
              nested: bool = False, select=None) -> list[int]:
    """``chosen`` (an object, anchored at its first index) with the objects of every other
    structure path of the anchor's colour (within ``SAME_COLOUR``) but a path covering the
    whole canvas (a background drawn as a path), back to front. An object anchored at a
    detail path is returned as it is. ``select``: a ``selector`` of the scene (with the same
    ``inside`` and ``nested``) to share with other calls."""
    if not chosen or scene.paths[chosen[0]].role != "structure":
        return chosen
    masks = scene_masks(scene) if masks is None else masks
    select = selector(scene, inside, masks, nested) if select is None else select
    colour = scene.paths[chosen[0]].fill[:3]
    found = set(chosen)
    for index, path in enumerate(scene.paths):
        if index not in found and path.role == "structure" and not masks[index].all() \
                and float(torch.linalg.vector_norm(path.fill[:3] - colour)) <= SAME_COLOUR:
            found.update(select(index))
    return sorted(found)


# -- colour: sRGB <-> Oklab (Björn Ottosson's published matrices) ----------------------
_M1 = np.array([[0.4122214708, 0.5363325363, 0.0514459929],
                [0.2119034982, 0.6806995451, 0.1073969566],
                [0.0883024619, 0.2817188376, 0.6299787005]])
_M2 = np.array([[0.2104542553, 0.7936177850, -0.0040720468],
                [1.9779984951, -2.4285922050, 0.4505937099],
                [0.0259040371, 0.7827717662, -0.8086757660]])


def _to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _to_srgb(c):
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def srgb_to_oklch(rgb) -> np.ndarray:
    """(..., 3) sRGB in [0, 1] -> (..., 3) OKLCh (L in [0, 1], chroma, hue in degrees)."""
    lms = np.cbrt(_to_linear(np.asarray(rgb, np.float64)) @ _M1.T)
    lab = lms @ _M2.T
    chroma = np.hypot(lab[..., 1], lab[..., 2])
    hue = np.degrees(np.arctan2(lab[..., 2], lab[..., 1])) % 360
    return np.stack([lab[..., 0], chroma, hue], axis=-1)


def _oklch_to_linear(lch) -> np.ndarray:
    lch = np.asarray(lch, np.float64)
    a = lch[..., 1] * np.cos(np.radians(lch[..., 2]))
    b = lch[..., 1] * np.sin(np.radians(lch[..., 2]))
    lms = np.stack([lch[..., 0], a, b], axis=-1) @ np.linalg.inv(_M2).T
    return (lms ** 3) @ np.linalg.inv(_M1).T


def oklch_to_srgb(lch) -> np.ndarray:
    """OKLCh -> sRGB in [0, 1]; a colour outside the sRGB gamut keeps its lightness and hue
    and loses chroma until it fits (clipping the channels instead would shift the hue)."""
    lch = np.array(lch, np.float64)
    linear = _oklch_to_linear(lch)
    outside = np.any((linear < -1e-7) | (linear > 1 + 1e-7), axis=-1)
    if np.any(outside):
        low, high = np.zeros(outside.shape), np.ones(outside.shape)
        for _ in range(40):  # bisection on the chroma factor
            middle = (low + high) / 2
            trial = lch.copy()
            trial[..., 1] = lch[..., 1] * middle
            fits = np.all((_oklch_to_linear(trial) >= -1e-7) & (_oklch_to_linear(trial) <= 1 + 1e-7), axis=-1)
            low, high = np.where(fits, middle, low), np.where(fits, high, middle)
        reduced = lch.copy()
        reduced[..., 1] = lch[..., 1] * np.where(outside, low, 1.0)
        linear = _oklch_to_linear(reduced)
    return _to_srgb(linear)


def shift_colour(rgb, hue: float = 0.0, saturation: float = 1.0, lightness: float = 0.0) -> np.ndarray:
    """sRGB (3,) in [0, 1] with its hue rotated by ``hue`` degrees, its chroma scaled by
    ``saturation`` and ``lightness`` (OKLab L, [-1, 1]) added, in OKLCh."""
    lch = srgb_to_oklch(np.asarray(rgb, np.float64))
    lch = np.array([np.clip(lch[0] + lightness, 0, 1), lch[1] * saturation, (lch[2] + hue) % 360])
    return oklch_to_srgb(lch)


def recolour(scene: Scene, indices: list[int], hue: float = 0.0, saturation: float = 1.0,
             lightness: float = 0.0) -> None:
    """Rotate the hue of the chosen paths by ``hue`` degrees, scale their chroma by
    ``saturation`` and add ``lightness`` (OKLab L, [-1, 1]) to all of them alike, so their
    lightness relative to one another is kept. Alpha is unchanged."""
    for index in indices:
        path = scene.paths[index]
        path.fill = torch.tensor([*shift_colour(path.fill[:3].numpy(), hue, saturation, lightness), float(path.fill[3])],
                                 dtype=torch.float32)


def first_layers(scene: Scene, count: int) -> Scene:
    """The scene cut to its first ``count`` layers (back to front)."""
    keep = set(scene.layers()[: max(0, count)])
    return scene.select(lambda path: path.layer in keep)


def first_paths(scene: Scene, count: int) -> Scene:
    """The scene cut to its first ``count`` paths in back-to-front order."""
    return Scene(scene.width, scene.height, scene.paths[: max(0, count)])

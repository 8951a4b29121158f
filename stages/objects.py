"""Ground-truth objects read from a vector source, as reference masks for the evaluation.

An image rendered from an SVG (an emoji, a clipart drawing) knows its objects: each
top-level element of the source (descending through a group that is the only drawn
element, as Inkscape's single layer is, or a lone ``<switch>``, as Illustrator's export
wraps its drawing) is one object. Each is rasterised alone on the
canvas, with every ancestor's transform and style kept, by resvg.

Output artifact, the layout of ``stages.segment`` plus what only true objects have:
``masks`` (bit-packed bool (M, H, W), the objects' full shapes, hidden parts included, in
document order: later objects are drawn in front), ``visible`` (the same, less what later
objects cover), ``mask_level`` (zeros), ``canvas`` [W, H].
"""
from __future__ import annotations

import copy
import gzip
import hashlib
import io
import logging
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from pipeline import Stage, UserError
from stages.masks import pack

log = logging.getLogger(__name__)

SVG_SUFFIXES = (".svg", ".svgz")  # .svgz: gzip-compressed, as Inkscape saves it
DRAWN = {"path", "rect", "circle", "ellipse", "line", "polyline", "polygon", "g", "use", "image", "text", "a", "switch"}
MARK = "data-layervec-object"
# CSS pixels per unit, for an SVG's width and height; resvg's default size when it has neither.
CSS_UNITS = {"": 1.0, "px": 1.0, "pt": 4 / 3, "pc": 16.0, "mm": 96 / 25.4, "cm": 96 / 2.54, "in": 96.0}
DEFAULT_SVG_SIZE = 100.0


def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _drawn_children(element) -> list:
    return [child for child in element if _local(child.tag) in DRAWN]


def object_elements(root) -> list:
    """The elements of a parsed SVG that are its objects, in document order."""
    objects = _drawn_children(root)
    while len(objects) == 1 and _local(objects[0].tag) in ("g", "switch") and _drawn_children(objects[0]):
        inner = _drawn_children(objects[0])
        # A switch draws only the first child a viewer supports: Illustrator wraps its whole
        # drawing in one, after a foreignObject of its own data.
        objects = inner[:1] if _local(objects[0].tag) == "switch" else inner
    return objects


def source_beside(image_path: str | Path) -> Path:
    """The SVG source of an image: the file of the same name with the suffix ``.svg``; an
    SVG input is its own."""
    path = Path(image_path)
    return path if path.suffix.lower() in SVG_SUFFIXES else path.with_suffix(".svg")


def read_svg(path: Path, what: str = "input") -> tuple[str, ET.Element]:
    """The text of an SVG file (``.svgz``: gzip-compressed) and its parsed root. Raises
    ``UserError`` naming ``what`` the file is for one that is no readable SVG document."""
    data = path.read_bytes()
    if path.suffix.lower() == ".svgz":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError) as error:
            raise UserError(f"{what} {str(path)!r} is not a readable .svgz ({error})") from None
    text = data.decode("utf-8", errors="replace")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        raise UserError(f"{what} {str(path)!r} is not a readable SVG (not valid XML: {error})") from None
    if _local(root.tag) != "svg":
        raise UserError(f"{what} {str(path)!r} is XML but not an SVG document (its root is <{root.tag}>)")
    return text, root


def _svg_length(value: str | None) -> float | None:
    """A positive SVG length in CSS pixels; None for a missing, relative (%, em) or bad one."""
    match = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([a-z]*)\s*", value or "")
    if not match or match[2] not in CSS_UNITS:
        return None
    try:
        number = float(match[1])
    except ValueError:
        return None
    return number * CSS_UNITS[match[2]] if math.isfinite(number) and number > 0 else None


def _view_box_size(root: ET.Element) -> tuple[float, float] | None:
    """(width, height) of a parsed SVG's viewBox; None without a usable one."""
    try:
        box = [float(v) for v in re.split(r"[\s,]+", root.get("viewBox", "").strip())]
    except ValueError:
        return None
    return (box[2], box[3]) if len(box) == 4 and all(math.isfinite(v) and v > 0 for v in box[2:]) else None


def svg_size(root: ET.Element) -> tuple[float, float]:
    """(width, height) in CSS pixels of a parsed SVG: its ``width`` and ``height``, the one
    missing taken from the viewBox's aspect, both missing the viewBox's own size."""
    box_size = _view_box_size(root)
    width, height = _svg_length(root.get("width")), _svg_length(root.get("height"))
    if width is None and height is None:
        return box_size or (DEFAULT_SVG_SIZE, DEFAULT_SVG_SIZE)
    if width is None:
        return (height * box_size[0] / box_size[1] if box_size else height), height
    if height is None:
        return width, (width * box_size[1] / box_size[0] if box_size else width)
    return width, height


def fill_view_box(root: ET.Element) -> tuple[float, float]:
    """The (width, height) of a parsed SVG's viewBox, giving it one first where it has none:
    the document's own size (``svg_size``), which is what its user units span without one.
    Drawn at another size, a document without a viewBox would show at its own scale, cut
    off or in a corner, not fitted (Inkscape's and Illustrator's files often have none)."""
    box = _view_box_size(root)
    if box is None:
        box = svg_size(root)
        root.set("viewBox", f"0 0 {box[0]:g} {box[1]:g}")
    return box


def rasterise(svg_text: str, width: int | None = None, height: int | None = None) -> np.ndarray:
    """RGBA in [0, 1] (H, W, 4), not premultiplied, of an SVG rendered by resvg at its own
    width and height, or at ``width`` x ``height`` pixels (its viewBox drawn onto them)."""
    import resvg_py
    from PIL import Image

    if width is not None and height is not None:
        # The document's own size, not resvg's: resvg keeps the aspect ratio of a size it
        # is given, and a viewBox of 64 x 38.4 at 64 px wide would come out 39 rows high.
        root = ET.fromstring(svg_text)
        fill_view_box(root)
        root.set("width", str(int(width)))
        root.set("height", str(int(height)))
        svg_text = ET.tostring(root, encoding="unicode")
    png = resvg_py.svg_to_bytes(svg_string=svg_text)
    with Image.open(io.BytesIO(bytes(png))) as image:
        return np.asarray(image.convert("RGBA"), dtype=np.float32) / 255.0


def draw_svg(svg_text: str, width: int, height: int, background=(1.0, 1.0, 1.0)) -> np.ndarray:
    """RGB in [0, 1] (height, width, 3), float64: what an SVG viewer (resvg) shows of
    ``svg_text`` scaled to width x height px, over ``background`` where nothing is drawn."""
    rgba = rasterise(svg_text, width, height).astype(np.float64)
    return rgba[..., :3] * rgba[..., 3:] + np.asarray(background, np.float64) * (1.0 - rgba[..., 3:])


def rasterise_alpha(svg_text: str) -> np.ndarray:
    """Alpha channel in [0, 1] (H, W) of an SVG rendered at its own width and height."""
    return rasterise(svg_text)[..., 3]


def object_masks(svg_text: str, width: int, height: int) -> np.ndarray:
    """Boolean (M, height, width) masks of the objects of ``svg_text`` stretched onto the
    canvas (its viewBox mapped onto width x height); a pixel belongs to an object where
    that object alone covers at least half of it."""
    root = ET.fromstring(svg_text)
    objects = object_elements(root)
    if not objects:
        raise UserError("the source SVG has no drawn element to take as an object")
    for index, element in enumerate(objects):
        element.set(MARK, str(index))
    fill_view_box(root)
    root.set("width", str(width))
    root.set("height", str(height))
    root.set("preserveAspectRatio", "none")
    masks = []
    for index in range(len(objects)):
        alone = copy.deepcopy(root)
        parents = {child: parent for parent in alone.iter() for child in parent}
        for element in [e for e in alone.iter() if e.get(MARK) not in (None, str(index))]:
            parents[element].remove(element)
        masks.append(rasterise_alpha(ET.tostring(alone, encoding="unicode")) >= 0.5)
    return np.stack(masks)


def visible_parts(masks: np.ndarray) -> np.ndarray:
    """Each mask less the union of the masks after it (drawn in front)."""
    visible = masks.copy()
    covered = np.zeros(masks.shape[1:], bool)
    for index in range(len(masks) - 1, -1, -1):
        visible[index] &= ~covered
        covered |= masks[index]
    return visible


class SvgObjects(Stage):
    """The objects of ``source`` (an SVG file; null: the ``.svg`` beside ``image``, the
    input's path) as reference masks on the loaded canvas."""

    VERSION = 2  # 2: a lone <switch> opened
    LIBRARIES = ("resvg-py", "numpy")
    UNKEYED = ("source", "image")  # the SVG's content enters the key, not where it lies

    def __init__(self, source: str | None = None, image: str | None = None):
        if source is None and image is None:
            raise UserError("evaluation/segmenter=svg needs evaluation.segmenter.source=PATH (or an input image "
                            "with an .svg of the same name beside it)")
        path = Path(source) if source is not None else source_beside(image)
        if not path.is_file():
            raise UserError(f"no SVG source at {str(path)!r}: pass evaluation.segmenter.source=PATH, or use "
                            "evaluation/segmenter=coarse for images without one")
        self.path = path
        self.text = read_svg(path, "the SVG source")[0]

    def fingerprint(self) -> str:
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def run(self, image: dict) -> dict:
        height, width = image["image"].shape[:2]
        try:
            masks = object_masks(self.text, width, height)
        except ValueError as error:  # resvg refuses the document
            raise UserError(f"the SVG source {str(self.path)!r} cannot be rendered ({error})") from None
        union = masks.any(0)
        if not union.any():
            log.warning("the objects of %s cover no pixel of the canvas", self.path)
        return {"masks": pack(masks), "visible": pack(visible_parts(masks)),
                "mask_level": np.zeros(len(masks), np.int64), "canvas": [width, height]}

    def report(self, artifact: dict, run_dir: Path) -> dict:
        return {"num_objects": int(len(artifact["mask_level"]))}

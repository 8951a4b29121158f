"""Step 0: read the input and fit it to the canvas.

The input is any raster PIL reads, or an SVG document (``.svg``, ``.svgz``), which resvg draws at
twice the canvas size, fitted to it then as a raster is: an emoji's 36 px source gives a
sharp 512 px canvas, not a 36 px raster scaled up.

Output artifact: ``image``, float32 (H, W, 3) RGB in [0, 1], long side ``size`` pixels;
``source_shape``, the input's own [height, width] in pixels (an SVG's ``width`` and
``height`` in CSS pixels), at which the export writes ``final.svg``; ``clear``.
"""
from __future__ import annotations

import contextlib
import logging
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from pipeline import Stage, UserError
from pipeline.hashing import hash_array
from stages.images import save_png
from stages.objects import SVG_SUFFIXES, fill_view_box, rasterise, read_svg, svg_size

log = logging.getLogger(__name__)

MIN_SIDE = 8  # pixels; anything smaller has no structure to vectorize
MAX_PIXELS = 100_000_000  # about 10000 x 10000; beyond that the header is likely absurd
MAX_CANVAS = 4096
# An SVG is drawn at this many times the canvas, then fitted to it as a raster is (box
# filter): its edges then cover pixels by their area. Drawn by resvg at the canvas size, the
# structure drew 8 of the 12 vector images worse (none better).
SVG_SUPERSAMPLE = 2
# An input with at least this share of clear pixels (alpha under a half) is transparent:
# transparency shapes its picture, and its SVG leaves the background undrawn. A button's
# rounded square filling an emoji's canvas leaves 0.99 % of it clear, in its four corners.
CLEAR_SHARE = 0.001


def _parse_colour(value) -> np.ndarray:
    colour = np.asarray(value, dtype=np.float64).reshape(-1)
    if colour.shape != (3,) or not np.all((colour >= 0) & (colour <= 1)):
        raise UserError(f"background must be three numbers in [0, 1], got {value!r}")
    return colour


@contextlib.contextmanager
def _own_size_limit():
    """Let PIL open any header, so that our limit (checked before decoding) names the size."""
    previous = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None
    try:
        yield
    finally:
        Image.MAX_IMAGE_PIXELS = previous


def decode(path: str | Path, background=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Decode any raster PIL reads, or an SVG at its own size, into float64 RGB (H, W, 3)
    in [0, 1].

    Alpha is composited over ``background``; grayscale, palette and 16-bit images are
    converted. Raises ``UserError`` with a one-line reason for anything unusable.
    """
    return decode_with_alpha(path, background)[0]


def decode_with_alpha(path: str | Path, background=(1.0, 1.0, 1.0),
                      size: int | None = None) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """``decode``'s RGB, the input's alpha, float64 (H, W) in [0, 1] (ones where it has
    none), and the input's own (height, width) in pixels. Given ``size``, an SVG is drawn
    with its long side ``SVG_SUPERSAMPLE`` x ``size`` px, for ``fit_canvas`` to bring down to
    ``size`` (a raster keeps its own pixels)."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"input {str(path)!r} does not exist; pass input=PATH to an image file")
    if path.is_dir():
        raise UserError(f"input {str(path)!r} is a directory, not an image file")
    if path.stat().st_size == 0:
        raise UserError(f"input {str(path)!r} is an empty file")
    if path.suffix.lower() in SVG_SUFFIXES:
        pixels, own = _read_svg(path, size)
    else:
        pixels = _read_raster(path)
        own = pixels.shape[:2]
    rgb, alpha = pixels[..., :3], pixels[..., 3:]
    colour = _parse_colour(background)
    if hidden_by_background(pixels, colour):
        shade = "#" + "".join(f"{round(c * 255):02x}" for c in colour)
        log.warning("input %r: its opaque pixels are nearly the colour of the background %s that transparency is "
                    "composited over, so little of the picture is left to draw; pass canvas.background=[R,G,B] "
                    "in [0, 1] (e.g. [0,0,0]) to draw it on another", str(path), shade)
    return rgb * alpha + colour * (1.0 - alpha), alpha[..., 0], (int(own[0]), int(own[1]))


def _read_raster(path: Path) -> np.ndarray:
    """Float64 RGBA (H, W, 4) in [0, 1] of a raster file, EXIF orientation applied."""
    try:
        with _own_size_limit(), Image.open(path) as image:
            width, height = image.size
            if width * height > MAX_PIXELS:
                raise UserError(
                    f"input {str(path)!r} declares {width}x{height} pixels, more than the {MAX_PIXELS:,} allowed; "
                    "downscale it first"
                )
            if min(width, height) < MIN_SIDE:
                raise UserError(f"input {str(path)!r} is {width}x{height} pixels; at least {MIN_SIDE} px per side needed")
            image.load()
            image = ImageOps.exif_transpose(image)
            return _to_rgba(image)
    except UserError:
        raise
    except UnidentifiedImageError as error:
        raise UserError(f"input {str(path)!r} is not a readable image ({type(error).__name__})") from error
    except (OSError, SyntaxError, ValueError, EOFError) as error:
        raise UserError(f"input {str(path)!r} is damaged or truncated ({error})") from error


def _read_svg(path: Path, size: int | None) -> tuple[np.ndarray, tuple[int, int]]:
    """Float64 RGBA (H, W, 4) in [0, 1] of an SVG file drawn by resvg with its long side
    ``SVG_SUPERSAMPLE`` x ``size`` px (its own size when None), and its own (height, width)
    in pixels."""
    root = read_svg(path)[1]
    width, height = svg_size(root)
    own = max(1, round(height)), max(1, round(width))
    box = fill_view_box(root)
    if abs(box[0] * height / (box[1] * width) - 1.0) < 0.01:
        # The viewBox fills the SVG's own frame: stretch it onto the canvas, whose rounding to
        # whole pixels would otherwise leave a sub-pixel strip clear. A viewBox of another
        # aspect keeps the document's own fit (letterboxed, by default), as a viewer shows it.
        root.set("preserveAspectRatio", "none")
    rows, columns = canvas_shape(height, width, size) if size is not None else own  # the aspect unrounded
    factor = SVG_SUPERSAMPLE if size is not None and max(rows, columns) * SVG_SUPERSAMPLE <= MAX_CANVAS else 1
    try:
        rgba = rasterise(ET.tostring(root, encoding="unicode"), columns * factor, rows * factor)
    except ValueError as error:  # resvg refuses the document
        raise UserError(f"input {str(path)!r} is an SVG that cannot be drawn ({error})") from None
    return rgba.astype(np.float64), own


def hidden_by_background(rgba: np.ndarray, background: np.ndarray, tolerance: float = 0.1) -> bool:
    """Whether compositing ``rgba`` (H, W, 4) in [0, 1] over ``background`` (RGB in [0, 1])
    hides its picture: transparency shapes it (at least 1 % of the pixels opaque, at least
    ``CLEAR_SHARE`` clear) and 95 % of the opaque ones lie within ``tolerance`` (RGB distance) of the
    background, as a white icon on a transparent canvas does over white."""
    opaque = rgba[..., 3] >= 0.5
    if not 0.01 <= float(opaque.mean()) <= 1.0 - CLEAR_SHARE:
        return False
    distance = np.linalg.norm(rgba[..., :3][opaque] - background, axis=-1)
    return float(np.mean(distance <= tolerance)) >= 0.95


def _to_rgba(image: Image.Image) -> np.ndarray:
    """Float64 RGBA in [0, 1] from any PIL mode, keeping 16-bit precision."""
    if image.mode in ("I;16", "I;16B", "I;16L", "I", "F"):
        values = np.asarray(image, dtype=np.float64)
        scale = 65535.0 if image.mode.startswith("I;16") or values.max(initial=0) > 255 else 255.0
        gray = np.clip(values / scale, 0.0, 1.0)
        return np.dstack([gray, gray, gray, np.ones_like(gray)])
    if image.mode in ("RGBA", "LA", "PA") or (image.mode == "P" and "transparency" in image.info):
        image = image.convert("RGBA")
    elif image.mode != "RGB":
        image = image.convert("RGB")
    array = np.asarray(image)
    if array.dtype == np.uint16:
        array = array / 65535.0
    else:
        array = array / 255.0
    if array.shape[-1] == 3:
        array = np.dstack([array, np.ones(array.shape[:2])])
    return array.astype(np.float64)


def canvas_shape(height: int, width: int, size: int) -> tuple[int, int]:
    """(height, width) in pixels of an input of ``height`` x ``width`` px fitted to a canvas
    whose long side is ``size``. Raises ``UserError`` when the short side would fall under
    ``MIN_SIDE`` (a long, thin input on a small canvas), saying which ``canvas.size`` does."""
    scale = size / max(height, width)
    new_h, new_w = max(1, round(height * scale)), max(1, round(width * scale))
    if min(new_w, new_h) < MIN_SIDE:
        needed = math.ceil((MIN_SIDE - 0.5) * max(height, width) / min(height, width))
        remedy = f"pass canvas.size={needed} or more, or crop it" if needed <= MAX_CANVAS else "crop it"
        raise UserError(f"the input is {width}x{height} px: on a {size} px canvas its short side would be "
                        f"{min(new_w, new_h)} px, under the {MIN_SIDE} needed; {remedy}")
    return new_h, new_w


def fit_canvas(rgb: np.ndarray, size: int) -> np.ndarray:
    """Resize so that the long side is ``size`` pixels, keeping the aspect ratio
    (``canvas_shape``, which raises for a canvas too thin)."""
    height, width = rgb.shape[:2]
    scale = size / max(height, width)
    new_h, new_w = canvas_shape(height, width, size)
    if (new_w, new_h) == (width, height):
        return rgb.astype(np.float32)
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
    resized = cv2.resize(rgb.astype(np.float32), (new_w, new_h), interpolation=interpolation)
    return np.clip(resized, 0.0, 1.0)


class LoadImage(Stage):
    """Decode ``path`` and fit it to a canvas whose long side is ``size`` pixels.

    The artifact's ``clear`` is the share of the input's pixels that are transparent
    (alpha under a half): the export leaves such a picture's background undrawn. Where that
    is at least ``CLEAR_SHARE``, ``alpha`` is the input's alpha fitted to the canvas,
    float32 (H, W) in [0, 1]: what is background there is what is clear
    (``stages.images.plain_background``), not what has the background's colour."""

    VERSION = 3  # 3: alpha
    LIBRARIES = ("pillow", "opencv-contrib-python-headless")
    UNKEYED = ("path",)

    def __init__(self, path: str, size: int = 512, background=(1.0, 1.0, 1.0)):
        if not isinstance(size, int) or isinstance(size, bool) or not (MIN_SIDE <= size <= MAX_CANVAS):
            raise UserError(f"canvas.size must be an integer from {MIN_SIDE} to {MAX_CANVAS}, got {size!r}")
        self.path, self.size, self.background = str(path), size, _parse_colour(background)
        self._decoded: tuple[np.ndarray, np.ndarray, tuple[int, int]] | None = None

    def _decode(self) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        if self._decoded is None:
            decoded, alpha, own = decode_with_alpha(self.path, self.background, self.size)
            canvas_shape(*decoded.shape[:2], self.size)  # a canvas too thin fails before anything runs
            self._decoded = decoded, alpha, own
        return self._decoded

    def fingerprint(self) -> str:
        # The key follows the decoded pixels, not the file name or its bytes; and the alpha
        # where there is one, since two inputs composited alike may differ in what is clear;
        # and an SVG's own size where its pixels do not tell it (final.svg is written at it).
        pixels, alpha, own = self._decode()
        key = hash_array(pixels) if alpha.min() >= 1.0 else hash_array(pixels) + hash_array(alpha)
        return key if own == pixels.shape[:2] else f"{key}:{own[0]}x{own[1]}"

    def run(self) -> dict:
        pixels, alpha, own = self._decode()
        artifact = {"image": fit_canvas(pixels, self.size), "source_shape": list(own),
                    "clear": round(float(np.mean(alpha < 0.5)), 6)}
        if artifact["clear"] >= CLEAR_SHARE:
            artifact["alpha"] = fit_canvas(alpha, self.size)
        return artifact

    def report(self, artifact: dict, run_dir: Path) -> dict:
        save_png(artifact["image"], run_dir / "input.png")
        height, width = artifact["image"].shape[:2]
        return {"canvas": {"width": width, "height": height}}


"""The Python API: ``vectorize(image, ...) -> Result``, the same run as the command line."""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from pipeline.errors import UserError
from pipeline.threads import threads_restored


@dataclass
class Layer:
    """One layer of the SVG, back to front: its index, its label and the ids of its paths."""

    index: int
    label: str
    path_ids: list[int]


@dataclass
class Result:
    """What one run made. ``svg``: the SVG text; ``metrics``: the figures of ``metrics.json``;
    ``files``: every file of the run folder (relative path -> bytes)."""

    svg: str
    metrics: dict[str, Any]
    files: dict[str, bytes] = field(repr=False)

    @property
    def scene(self):
        """The SVG read back as a ``vector.scene.Scene`` (points in canvas pixels)."""
        from vector.svg import from_svg

        return from_svg(self.svg)[0]

    @property
    def layers(self) -> list[Layer]:
        from vector.svg import layer_label

        scene = self.scene
        return [Layer(layer, layer_label(scene, layer), [p.id for p in scene.paths if p.layer == layer])
                for layer in scene.layers()]

    def save(self, folder) -> Path:
        """Write the run folder (``final.svg``, ``metrics.json``, the renders ...) into ``folder``."""
        folder = Path(folder)
        for name, data in self.files.items():
            target = folder / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        return folder


def _as_file(image, scratch: Path) -> Path:
    """A path to read ``image`` from: a path as it is; a PIL image or an (H, W, 3|4) array
    (uint8, or floats in [0, 1], stored at 8 bits) written losslessly as a PNG."""
    from PIL import Image

    if isinstance(image, (str, Path)):
        return Path(image).expanduser()
    if isinstance(image, Image.Image):
        picture = image if image.mode in ("RGB", "RGBA", "L", "LA", "P", "I;16") else image.convert("RGBA")
    elif isinstance(image, np.ndarray):
        array = image
        if array.ndim != 3 or array.shape[2] not in (3, 4):
            raise UserError(f"an image array must be (H, W, 3) or (H, W, 4), got shape {array.shape}")
        if np.issubdtype(array.dtype, np.floating):
            if not np.isfinite(array).all() or array.min() < 0 or array.max() > 1:
                raise UserError("a float image array must hold values in [0, 1]")
            array = np.round(array * 255.0).astype(np.uint8)
        elif array.dtype != np.uint8:
            raise UserError(f"an image array must be uint8 or float in [0, 1], got {array.dtype}")
        picture = Image.fromarray(np.ascontiguousarray(array))
    else:
        raise UserError(f"image must be a path, a PIL image or a numpy array, got {type(image).__name__}")
    path = scratch / "image.png"
    picture.save(path)
    return path


def compose(overrides: Sequence[str] = ()):
    """The config of a run with Hydra ``overrides`` (``key=value``, ``group=option``)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir, initialize_config_module

    from layervec.app import _USER_ERRORS, CHECKOUT, _one_line, register_resolvers

    register_resolvers()
    start = (initialize_config_dir(config_dir=str(CHECKOUT / "conf"), version_base="1.3") if CHECKOUT
             else initialize_config_module(config_module="layervec.conf", version_base="1.3"))
    try:
        with start:
            return hydra_compose(config_name="config", overrides=list(overrides))
    except _USER_ERRORS as error:
        raise UserError(_one_line(error)) from None


def vectorize(image, num_paths: int = 128, canvas_size: int = 256, overrides: Sequence[str] = (),
              cache_dir=None) -> Result:
    """Vectorize ``image`` (a path to a raster or an SVG, a PIL image or an (H, W, 3|4)
    array) into ``num_paths`` paths on a canvas whose long side is ``canvas_size`` pixels;
    ``overrides`` are the command line's (``simplifier=l0``, ``visual.iterations=50``) and
    win over the keywords. ``cache_dir``: the cache to use (default: the command line's).
    Raises ``UserError`` with a one-line reason for bad input or settings."""
    from layervec.app import execute

    if isinstance(overrides, str):
        raise UserError("overrides must be a list of key=value strings, not one string")
    with tempfile.TemporaryDirectory(prefix="layervec-") as scratch:
        scratch = Path(scratch)
        cfg = compose([f"num_paths={int(num_paths)}", f"canvas.size={int(canvas_size)}", *overrides])
        cfg.input = str(_as_file(image, scratch))
        if cache_dir is not None:
            cfg.cache_dir = str(Path(cache_dir).expanduser().absolute())
        run_dir = scratch / "run"
        with threads_restored():  # the run sets its own thread policy; the caller gets its own back
            metrics = execute(cfg, run_dir)
        files = {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}
    return Result(files["final.svg"].decode("utf-8"), metrics, files)

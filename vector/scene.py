"""A scene: an ordered list of closed cubic Bezier paths, back to front.

A path with S segments stores ``points`` as a (3S, 2) float tensor in pixels:
``P0 c0 d0 P1 c1 d1 ... P(S-1) c(S-1) d(S-1)``; segment i runs from ``P_i`` through the
controls ``c_i, d_i`` to ``P_(i+1)``, and the last one closes back to ``P0``. A path may
instead hold several closed contours (holes, pieces): ``contours`` lists their segment
counts, each contour closing back to its own first point. ``fill`` is
RGBA in [0, 1]. ``layer`` numbers layers from the back, ``role`` says which stage owns the
path (``structure`` or ``visual``), ``id`` is stable across stages and files.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

ROLES = ("structure", "visual")


@dataclass
class Path:
    points: torch.Tensor  # (3S, 2) pixels
    fill: torch.Tensor  # (4,) RGBA in [0, 1]
    layer: int = 0
    role: str = "structure"
    id: int = 0
    frozen: bool = False
    contours: list[int] | None = None  # segments per closed contour; None = one contour

    @property
    def num_segments(self) -> int:
        return self.points.shape[0] // 3

    def clone(self) -> "Path":
        return Path(self.points.detach().clone(), self.fill.detach().clone(), self.layer, self.role, self.id, self.frozen,
                    None if self.contours is None else list(self.contours))


@dataclass
class Scene:
    width: int
    height: int
    paths: list[Path] = field(default_factory=list)
    # The size (width, height) the SVG is shown at, when not the canvas: the canvas is its
    # viewBox, so a 256 px optimisation of a 4000 px photo is drawn 4000 px wide.
    display: tuple[int, int] | None = None

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def num_layers(self) -> int:
        return len({path.layer for path in self.paths})

    def next_id(self) -> int:
        return max((path.id for path in self.paths), default=-1) + 1

    def append(self, points, fill, layer: int = 0, role: str = "structure", frozen: bool = False,
               contours: list[int] | None = None) -> Path:
        """Add a path in front of all others, with a fresh id; return it."""
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, not {role!r}")
        contours = None if contours is None or len(contours) <= 1 else [int(c) for c in contours]
        path = Path(_as_points(points), _as_fill(fill), int(layer), role, self.next_id(), frozen, contours)
        self.paths.append(path)
        return path

    def insert(self, index: int, points, fill, layer: int = 0, role: str = "structure") -> Path:
        """Add a path at position ``index`` of the back-to-front order, with a fresh id."""
        path = Path(_as_points(points), _as_fill(fill), int(layer), role, self.next_id())
        self.paths.insert(index, path)
        return path

    def select(self, keep: Callable[[Path], bool]) -> "Scene":
        """A scene of the paths for which ``keep`` is true (shared, not copied), same order."""
        return Scene(self.width, self.height, [path for path in self.paths if keep(path)])

    def freeze(self, keep: Callable[[Path], bool] = lambda path: True) -> None:
        """Mark the chosen paths frozen: optimisers leave them alone."""
        for path in self.paths:
            if keep(path):
                path.frozen = True

    def clone(self) -> "Scene":
        return Scene(self.width, self.height, [path.clone() for path in self.paths])

    def by_id(self, path_id: int) -> Path:
        for path in self.paths:
            if path.id == path_id:
                return path
        raise KeyError(f"no path with id {path_id}")

    def layers(self) -> list[int]:
        return sorted({path.layer for path in self.paths})

    # -- artifacts ------------------------------------------------------------------
    def to_arrays(self, prefix: str = "scene") -> dict[str, object]:
        """The scene as plain arrays (for the cache); ``from_arrays`` reverses it."""
        paths = self.paths
        return {
            f"{prefix}_points": np.concatenate([p.points.detach().cpu().numpy() for p in paths]).astype(np.float32)
            if paths else np.zeros((0, 2), np.float32),
            f"{prefix}_segments": np.array([p.num_segments for p in paths], np.int64),
            f"{prefix}_fills": np.stack([p.fill.detach().cpu().numpy() for p in paths]).astype(np.float32)
            if paths else np.zeros((0, 4), np.float32),
            f"{prefix}_layers": np.array([p.layer for p in paths], np.int64),
            f"{prefix}_roles": np.array([p.role for p in paths], dtype="<U16"),
            f"{prefix}_ids": np.array([p.id for p in paths], np.int64),
            f"{prefix}_frozen": np.array([p.frozen for p in paths], bool),
            f"{prefix}_contours": np.array([n for p in paths for n in (p.contours or [p.num_segments])], np.int64),
            f"{prefix}_num_contours": np.array([len(p.contours or [0]) for p in paths], np.int64),
            f"{prefix}_canvas": [self.width, self.height],
        }

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str = "scene", device: str | torch.device = "cpu") -> "Scene":
        width, height = arrays[f"{prefix}_canvas"]
        points = torch.as_tensor(np.asarray(arrays[f"{prefix}_points"]), dtype=torch.float32, device=device)
        counts = [3 * int(s) for s in arrays[f"{prefix}_segments"]]
        chunks = torch.split(points, counts) if counts else []
        fills = torch.as_tensor(np.asarray(arrays[f"{prefix}_fills"]), dtype=torch.float32, device=device)
        paths = [
            Path(chunk.clone(), fills[i].clone(), int(layer), str(role), int(pid), bool(frozen))
            for i, (chunk, layer, role, pid, frozen) in enumerate(zip(
                chunks, arrays[f"{prefix}_layers"], arrays[f"{prefix}_roles"], arrays[f"{prefix}_ids"],
                arrays[f"{prefix}_frozen"]))
        ]
        if f"{prefix}_num_contours" in arrays:
            sizes = np.split(np.asarray(arrays[f"{prefix}_contours"]), np.cumsum(arrays[f"{prefix}_num_contours"])[:-1])
            for path, contour in zip(paths, sizes):
                path.contours = [int(c) for c in contour] if len(contour) > 1 else None
        return cls(int(width), int(height), paths)


def _as_points(points) -> torch.Tensor:
    points = torch.as_tensor(points, dtype=torch.float32)
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] % 3 != 0:
        raise ValueError(f"path points must be a (3S, 2) array, got shape {tuple(points.shape)}")
    return points


def _as_fill(fill) -> torch.Tensor:
    fill = torch.as_tensor(fill, dtype=torch.float32).reshape(-1)
    if fill.shape[0] == 3:
        fill = torch.cat([fill, torch.ones(1)])
    if fill.shape[0] != 4:
        raise ValueError(f"fill must be RGB or RGBA, got {fill.shape[0]} values")
    return fill


"""Differentiable rasterizer for closed cubic Bezier paths, in plain PyTorch.

Coverage of a pixel by a path comes from the signed distance ``sd`` of the pixel centre
to the path's boundary (positive inside, by the fill rule): ``smoothstep((sd + r) / 2r)``,
a prefilter ``r`` px wide on either side of the edge (``FILTER_RADIUS``, or what an
optimisation stage sets with ``prefilter``). Paths are composited
back to front with the 'over' rule. Gradients reach control points (through the distances of the
pixels in the anti-aliasing band) and fills (through compositing).

How it stays fast on a CPU:
- every cubic segment becomes a polyline of ``SAMPLES`` points, more on a long segment
  (no chord longer than ``MAX_CHORD``: fitted outlines have few, long segments, and a
  polyline inside a curve's bulge draws edges that a viewer, drawing the curve, does not);
- each path is handled only inside its bounding box (plus the prefilter's band); all boxes of a
  scene live in one flat buffer, each box row one pixel wider than the box;
- the winding number comes from edge crossings per pixel row (scatter-added into the
  buffer) and one cumulative sum: every row's crossings sum to zero for a closed path, so
  a single cumsum over the whole flat buffer gives every box's winding at once;
- the nearest edge is searched without autograd, only over the pixels within the
  prefilter's reach of each edge's box (one reduction of a packed distance-and-candidate
  key), and the distance is then recomputed for band pixels only, by an autograd function
  with its gradient written out (the gradient of a min is that of its argmin);
- compositing is an autograd function of its own that walks the paths' boxes and uses the
  closed form dI/d(alpha_k) = T_k (c_k - I_(k-1)) on the way back; small paths are walked
  by depth level, all the paths of a level (disjoint boxes) at once.
"""
from __future__ import annotations

import contextlib
import contextvars
from dataclasses import dataclass
from typing import Iterator, Sequence

import torch

SAMPLES = 8  # polyline points per cubic segment, at least
MAX_CHORD = 4.0  # px: ... and more on a long segment, so that no chord is longer than this,
MAX_SAMPLES = 64  # ... up to this many
FILL_RULES = ("nonzero", "evenodd")
_NO_KEY = torch.iinfo(torch.long).max  # no candidate within the prefilter's reach
# Mean box area (px) up to which compositing walks depth levels rather than paths: below
# it the walk is bound by launches per path, above it by the gathers per pixel (measured:
# 110 small paths 5.8 -> 1.7 ms forward and back; 112 photo paths of 1400 px each 9.6 ms
# path by path, 14.6 ms by level).
LEVEL_AREA = 256
# Half the width (px) of the anti-aliasing prefilter. What a user sees is the SVG drawn by
# a viewer, whose anti-aliasing is about one pixel's area: at 0.6 this rasterizer's renders
# come closest to resvg's (46 dB PSNR on random stars, against 38 dB at 1 px and 43 dB at
# 0.5). An optimisation under a wider, blurrier filter leaves edges that a viewer draws
# sharper and worse: at 1 px the development set's SVGs, drawn by resvg, had 1.4x the MSE
# they have at 0.6 (flat artwork 1.5x; photos the same).
FILTER_RADIUS = 0.6
_RADIUS = contextvars.ContextVar("filter_radius", default=FILTER_RADIUS)


def filter_radius() -> float:
    """The prefilter's half width (px) that coverage uses here and now."""
    return _RADIUS.get()


@contextlib.contextmanager
def prefilter(radius: float) -> Iterator[None]:
    """Coverage computed inside the block uses a prefilter ``radius`` px (> 0) wide on either
    side of an edge instead of ``FILTER_RADIUS``: an optimisation's choice for its canvas
    (a photo's soft edges give paths more to follow through a wider band)."""
    radius = float(radius)
    if not radius > 0:
        raise ValueError(f"the prefilter radius must be positive, got {radius}")
    token = _RADIUS.set(radius)
    try:
        yield
    finally:
        _RADIUS.reset(token)


@dataclass
class Coverage:
    """Per-path coverage of a scene, each path inside its own box.

    ``values`` is a flat tensor holding, for path k, an (h_k, w_k + 1) block at
    ``offsets[k]`` (the last column is scratch); ``boxes[k]`` = (x0, y0, x1, y1) in pixels,
    empty when the path is off canvas. Values are in [0, 1], differentiable.
    """

    values: torch.Tensor
    boxes: list[tuple[int, int, int, int]]
    offsets: list[int]
    width: int
    height: int

    def crop(self, k: int) -> torch.Tensor:
        """Coverage of path ``k`` inside its box, (h, w)."""
        x0, y0, x1, y1 = self.boxes[k]
        h, w = y1 - y0, x1 - x0
        return self.values[self.offsets[k]: self.offsets[k] + h * (w + 1)].view(h, w + 1)[:, :w]

    def dense(self, k: int) -> torch.Tensor:
        """Coverage of path ``k`` on the whole canvas, (H, W)."""
        full = self.values.new_zeros(self.height, self.width)
        x0, y0, x1, y1 = self.boxes[k]
        if x1 > x0 and y1 > y0:
            full[y0:y1, x0:x1] = self.crop(k)
        return full

    def covers_canvas(self, k: int) -> bool:
        """Whether path ``k`` covers every pixel of the canvas fully (to within 1e-3): a
        backdrop, which the SVG writes as its background (``vector.svg.split_backdrop``)."""
        if tuple(self.boxes[k]) != (0, 0, self.width, self.height):
            return False
        return float(self.crop(k).detach().min()) >= 1.0 - 1e-3

    def only(self, keep: Sequence[bool]) -> "Coverage":
        """The same coverage with the paths not in ``keep`` left out of compositing."""
        boxes = [box if flag else (0, 0, 0, 0) for box, flag in zip(self.boxes, keep)]
        return Coverage(self.values, boxes, self.offsets, self.width, self.height)

    def union(self, paths: Sequence[int], level: float):
        """A numpy boolean (H, W), without gradients: where any of ``paths`` covers at least
        ``level`` of a pixel."""
        import numpy as np

        union = np.zeros((self.height, self.width), bool)
        with torch.no_grad():
            for k in paths:
                x0, y0, x1, y1 = self.boxes[k]
                union[y0:y1, x0:x1] |= (self.crop(k) >= level).cpu().numpy()
        return union

    def masks(self) -> torch.Tensor:
        """All paths' coverage on the canvas, (P, H, W), without gradients."""
        with torch.no_grad():
            return torch.stack([self.dense(k) for k in range(len(self.boxes))]) if self.boxes else \
                self.values.new_zeros(0, self.height, self.width)


def _contour_sizes(points: Sequence[torch.Tensor], contours: Sequence | None) -> list[list[int]]:
    """Segments per closed contour of each path (one contour of all its segments by default)."""
    if contours is None:
        return [[p.shape[0] // 3] for p in points]
    return [[int(c) for c in sizes] if sizes is not None else [p.shape[0] // 3] for p, sizes in zip(points, contours)]


def _check(points: Sequence[torch.Tensor], sizes: list[list[int]], ids: Sequence | None) -> None:
    for k, p in enumerate(points):
        name = f"path {ids[k] if ids is not None else k}"
        if p.ndim != 2 or p.shape[-1] != 2 or p.shape[0] < 3 or p.shape[0] % 3:
            raise ValueError(f"{name}: points must be (3S, 2) with S >= 1 segments, got {tuple(p.shape)}")
        if sum(sizes[k]) != p.shape[0] // 3 or min(sizes[k]) < 1:
            raise ValueError(f"{name}: contour sizes {sizes[k]} do not split its {p.shape[0] // 3} segments")


def _polylines(points: Sequence[torch.Tensor], sizes: list[list[int]], ids: Sequence | None):
    """Sample all paths; return vertices (E, 2), next-vertex index (E,), path of each (E,).
    Raises ``ValueError`` naming the first path with a NaN or infinite point.

    A path is one or more closed contours; contour c owns a run of consecutive segments,
    and its last segment (and last polyline vertex) wraps to its own first point.
    """
    device = points[0].device
    control = torch.cat(list(points))  # (sum 3S, 2); global point index = 3 x global segment index
    # One test for all paths (a test per path costs more than the check is worth each step).
    if not bool(torch.isfinite(control.detach()).all()):
        bad = next(k for k, p in enumerate(points) if not torch.isfinite(p).all())
        raise ValueError(f"path {ids[bad] if ids is not None else bad}: points contain NaN or infinity")
    per_contour = torch.tensor([n for path in sizes for n in path], device=device)
    path_of_contour = torch.repeat_interleave(torch.arange(len(points), device=device),
                                              torch.tensor([len(path) for path in sizes], device=device))
    contour_of_segment = torch.repeat_interleave(torch.arange(per_contour.shape[0], device=device), per_contour)
    contour_start = torch.cumsum(per_contour, 0) - per_contour  # first segment of each contour
    local = torch.arange(int(per_contour.sum()), device=device) - contour_start[contour_of_segment]
    base = 3 * contour_start[contour_of_segment]
    count = 3 * per_contour[contour_of_segment]
    offsets = torch.arange(4, device=device)
    index = base[:, None] + (3 * local[:, None] + offsets) % count[:, None]  # (nseg, 4)
    corners = control[index]  # (nseg, 4, 2)
    with torch.no_grad():
        # Enough samples that no chord is longer than MAX_CHORD: the curve bulges past a
        # chord of length L by about L^2 k / 8 (k its curvature), and a viewer draws the curve.
        reach = (corners[:, 1:] - corners[:, :-1]).norm(dim=-1).sum(1)
        samples = torch.ceil(reach / MAX_CHORD).clamp_(SAMPLES, MAX_SAMPLES).long()
    segment, rank = _enumerate(samples)
    t = (rank.to(control.dtype) / samples.index_select(0, segment).to(control.dtype))[:, None]
    mt = 1 - t
    basis = torch.cat([mt ** 3, 3 * mt ** 2 * t, 3 * mt * t ** 2, t ** 3], dim=1)  # (V, 4)
    vertices = torch.einsum("vj,vjd->vd", basis, corners.index_select(0, segment))
    path_of_vertex = path_of_contour[contour_of_segment].index_select(0, segment)
    vertex_count = torch.zeros_like(per_contour).index_add_(0, contour_of_segment, samples)
    vertex_start = torch.cumsum(vertex_count, 0) - vertex_count
    following = torch.arange(vertices.shape[0], device=device) + 1
    following[vertex_start + vertex_count - 1] = vertex_start
    return vertices, following, path_of_vertex


def _enumerate(counts: torch.Tensor):
    """For items with ``counts``, return (item of each slot, rank of the slot in its item)."""
    total = int(counts.sum())
    owner = torch.repeat_interleave(torch.arange(counts.shape[0], device=counts.device), counts)
    start = torch.cumsum(counts, 0) - counts
    rank = torch.arange(total, device=counts.device) - start.index_select(0, owner)
    return owner, rank


class _Band(torch.autograd.Function):
    """Coverage of band pixels, smoothstep((sign d + r) / 2r) with r = ``radius`` (px), d the
    pixel centre's distance to its edge from vertex ``first`` to vertex ``second`` (indices
    into ``vertices`` (E, 2)).

    The gradient is written out: with t the clamped foot of the pixel on the edge and n the
    unit vector from there to the pixel, dd/d(first) = -(1 - t) n and dd/d(second) = -t n.
    A dozen operations over the band instead of the graph autograd would record.
    """

    @staticmethod
    def forward(ctx, vertices, first, second, px, py, sign, radius):
        a, b = vertices.index_select(0, first), vertices.index_select(0, second)
        ex, ey = (b - a).unbind(1)
        wx, wy = px - a[:, 0], py - a[:, 1]
        t = torch.addcmul(wx * ex, wy, ey).div_(torch.addcmul(ex * ex, ey, ey).clamp_min_(1e-12)).clamp_(0.0, 1.0)
        qx, qy = wx.addcmul_(t, ex, value=-1.0), wy.addcmul_(t, ey, value=-1.0)
        d = torch.addcmul(qx * qx, qy, qy).add_(1e-12).sqrt_()
        s = (sign * d).add_(radius).mul_(0.5 / radius).clamp_(0.0, 1.0)
        ctx.save_for_backward(first, second, t, qx.div_(d), qy.div_(d), s, sign)
        ctx.vertices, ctx.radius = vertices.shape, radius
        return s * s * (3.0 - 2.0 * s)

    @staticmethod
    def backward(ctx, grad):
        first, second, t, nx, ny, s, sign = ctx.saved_tensors
        # d smooth / d d = 6 s (1 - s) sign / 2r, which is 0 where s is clamped.
        g = grad * s * (1.0 - s) * sign * (-3.0 / ctx.radius)
        n = torch.stack([nx, ny], 1) * g[:, None]
        out = n.new_zeros(ctx.vertices)
        out.index_add_(0, first, n * (1.0 - t)[:, None])
        out.index_add_(0, second, n * t[:, None])
        return out, None, None, None, None, None, None


def coverage(points: Sequence[torch.Tensor], width: int, height: int, fill_rule: str = "nonzero",
             ids: Sequence | None = None, contours: Sequence | None = None) -> Coverage:
    """Anti-aliased coverage of each closed path, differentiable in ``points`` (pixels).

    ``contours`` gives, per path, the segment counts of its closed contours (None: one
    contour), so a path can have holes or several pieces under its fill rule. Raises ``ValueError`` naming the path (its id from ``ids`` or its index) for NaN or
    infinite points or fewer than one segment.
    """
    if fill_rule not in FILL_RULES:
        raise ValueError(f"fill_rule must be one of {FILL_RULES}, not {fill_rule!r}")
    points = list(points)
    if not points:
        return Coverage(torch.zeros(0), [], [], width, height)
    sizes = _contour_sizes(points, contours)
    _check(points, sizes, ids)
    device = points[0].device
    vertices, following, path_of_vertex = _polylines(points, sizes, ids)
    num_paths = len(points)

    with torch.no_grad():
        v = vertices.detach()
        ax, ay = v[:, 0], v[:, 1]
        bx, by = v.index_select(0, following).unbind(1)
        # Boxes: the path's extent plus the prefilter's band, clipped to the canvas.
        big = torch.finfo(v.dtype).max
        lo = torch.full((num_paths, 2), big, dtype=v.dtype, device=device).scatter_reduce(0, path_of_vertex[:, None].expand(-1, 2), v, "amin")
        hi = torch.full((num_paths, 2), -big, dtype=v.dtype, device=device).scatter_reduce(0, path_of_vertex[:, None].expand(-1, 2), v, "amax")
        reach = filter_radius()
        x0 = torch.floor(lo[:, 0] - reach).clamp(0, width).long()
        y0 = torch.floor(lo[:, 1] - reach).clamp(0, height).long()
        x1 = torch.ceil(hi[:, 0] + reach).clamp(0, width).long()
        y1 = torch.ceil(hi[:, 1] + reach).clamp(0, height).long()
        w = (x1 - x0).clamp_min(0)
        h = (y1 - y0).clamp_min(0)
        stride = w + 1
        size = torch.where(w > 0, h * stride, torch.zeros_like(h))
        offset = torch.cumsum(size, 0) - size
        total = int(size.sum())

        # Per-edge values are gathered with index_select, each group stacked into one
        # gather: advanced indexing and boolean masks cost several times more here.
        per_edge = torch.stack([x0, y0, w, h, stride, offset], 1).index_select(0, path_of_vertex)
        px0, py0, pw, ph, pstride, poffset = per_edge.unbind(1)
        geometry = torch.stack([ax, ay, bx, by], 1)

        # Winding: a crossing of the row through pixel centres y + 0.5 at x adds the edge's
        # direction to the first pixel whose centre lies at or right of x.
        ymin, ymax = torch.minimum(ay, by), torch.maximum(ay, by)
        row_start = torch.maximum(torch.ceil(ymin - 0.5).long(), py0)
        row_end = torch.minimum(torch.ceil(ymax - 0.5).long(), py0 + ph)
        crossings = (row_end - row_start).clamp_min(0) * (pw > 0)
        edge, rank = _enumerate(crossings)
        start_x, start_y, slot, row_width = torch.stack(
            [px0, row_start, poffset - py0 * pstride, pw], 1).index_select(0, edge).unbind(1)
        xa, ya, xb, yb = geometry.index_select(0, edge).unbind(1)
        row = start_y + rank
        yc = row.to(v.dtype) + 0.5
        xc = xa + (yc - ya) * (xb - xa) / (yb - ya)
        column = torch.minimum((torch.ceil(xc - 0.5).long() - start_x).clamp_min(0), row_width)
        direction = torch.where(yb > ya, 1, -1).to(torch.int32)
        stride_e = pstride.index_select(0, edge)
        winding = torch.zeros(total + 1, dtype=torch.int32, device=device)
        winding.index_add_(0, slot + row * stride_e + column, direction)
        winding = torch.cumsum(winding[:total], 0, dtype=torch.int32)
        inside = winding != 0 if fill_rule == "nonzero" else (winding % 2) != 0

        # Pixels whose centre is within the prefilter's reach of each edge (by the edge's
        # box), inside the path's box.
        col_lo = torch.maximum(torch.ceil(torch.minimum(ax, bx) - reach - 0.5).long(), px0)
        col_hi = torch.minimum(torch.floor(torch.maximum(ax, bx) + reach - 0.5).long(), px0 + pw - 1)
        row_lo = torch.maximum(torch.ceil(ymin - reach - 0.5).long(), py0)
        row_hi = torch.minimum(torch.floor(ymax + reach - 0.5).long(), py0 + ph - 1)
        nx = (col_hi - col_lo + 1).clamp_min(0)
        ny = (row_hi - row_lo + 1).clamp_min(0)
        edge, rank = _enumerate(nx * ny)
        # A candidate is the pixel (col_lo + column, row_lo + down) of its edge's box; what
        # depends on the edge alone is worked out per edge and gathered once.
        base = poffset - py0 * pstride - px0 + row_lo * pstride + col_lo  # flat index of (col_lo, row_lo)
        span, base, skip = torch.stack([nx, base, pstride - nx], 1).index_select(0, edge).unbind(1)
        down = torch.div(rank, span, rounding_mode="floor")
        column = rank - down * span
        flat = base + rank + down * skip
        run_x, run_y = bx - ax, by - ay
        to_x, to_y, ex, ey, inverse = torch.stack(
            [col_lo + 0.5 - ax, row_lo + 0.5 - ay, run_x, run_y, 1.0 / (run_x * run_x + run_y * run_y).clamp_min(1e-12)],
            1).index_select(0, edge).unbind(1)
        # Squared distance of each candidate to its edge, in as few passes over the
        # candidates as the arithmetic allows (they are the bulk of the work).
        dx = column.to(v.dtype).add_(to_x)
        dy = down.to(v.dtype).add_(to_y)
        t = torch.addcmul(dx * ex, dy, ey).mul_(inverse).clamp_(0.0, 1.0)
        dx.addcmul_(t, ex, value=-1.0)
        dy.addcmul_(t, ey, value=-1.0)
        squared = torch.addcmul(dx * dx, dy, dy)
        # Each pixel's nearest candidate within reach, ties to the first, in one reduction:
        # the key orders by squared distance (the bits of a non-negative float32 order as
        # integers do), then by candidate.
        count = edge.shape[0]
        key = (squared.float().view(torch.int32).long() << 32) | torch.arange(count, device=device)
        key.masked_fill_(squared >= reach * reach, _NO_KEY)
        best = torch.full((total,), _NO_KEY, dtype=torch.long, device=device).scatter_reduce_(0, flat, key, "amin")
        band = (best != _NO_KEY).nonzero().squeeze(1)
        pick = best.index_select(0, band) & 0xFFFFFFFF
        band_edge = edge.index_select(0, pick)
        band_x = (col_lo.index_select(0, band_edge) + column.index_select(0, pick)).to(v.dtype) + 0.5
        band_y = (row_lo.index_select(0, band_edge) + down.index_select(0, pick)).to(v.dtype) + 0.5
        sign = torch.where(inside.index_select(0, band), 1.0, -1.0).to(v.dtype)

    # With gradients: the band pixels' coverage from their distance to their nearest edge.
    smooth = _Band.apply(vertices, band_edge, following.index_select(0, band_edge), band_x, band_y, sign, reach)
    # In place on a fresh tensor: autograd records it, and the buffer is not copied again.
    values = inside.to(v.dtype).index_put_((band,), smooth)

    boxes = list(zip(x0.tolist(), y0.tolist(), x1.tolist(), y1.tolist()))
    boxes = [box if box[2] > box[0] and box[3] > box[1] else (0, 0, 0, 0) for box in boxes]
    return Coverage(values, boxes, offset.tolist(), width, height)


def join(parts: Sequence[Coverage], picks: Sequence[tuple[int, int] | None]) -> Coverage:
    """One coverage whose path i is path ``picks[i][1]`` of ``parts[picks[i][0]]``, or is not
    drawn where ``picks[i]`` is None; the parts share one canvas.

    Lets an optimiser compute the coverage of the paths it does not move once, and join it
    each step with the coverage of those it moves: compositing and gradients are those of
    the whole scene.
    """
    width, height = parts[0].width, parts[0].height
    shifts, total = [], 0
    for part in parts:
        if (part.width, part.height) != (width, height):
            raise ValueError("joined coverages must share the canvas")
        shifts.append(total)
        total += part.values.shape[0]
    boxes = [(0, 0, 0, 0) if pick is None else parts[pick[0]].boxes[pick[1]] for pick in picks]
    offsets = [0 if pick is None else parts[pick[0]].offsets[pick[1]] + shifts[pick[0]] for pick in picks]
    values = torch.cat([part.values for part in parts if part.values.numel()]) if total else parts[0].values
    return Coverage(values, boxes, offsets, width, height)


class FrozenPart:
    """The paths an optimiser does not move, prepared once for many steps.

    ``points`` (per path (3S, 2), pixels), ``fills`` (P, 4) and ``moving`` (per path, bool)
    describe the whole scene, back to front. The frozen paths behind every moving one are
    drawn into ``backdrop`` (H, W, 3) over ``background``; the coverage of the other frozen
    paths is kept. ``coverage(moving_points)`` then gives each step the coverage of the
    whole scene (frozen paths behind the backdrop not drawn again) to composite over the
    backdrop, with the gradients of a full render.
    """

    def __init__(self, points: Sequence[torch.Tensor], fills: torch.Tensor, moving: Sequence[bool], width: int,
                 height: int, background, contours: Sequence | None = None, ids: Sequence | None = None):
        contours = list(contours) if contours is not None else [None] * len(points)
        ids = list(ids) if ids is not None else list(range(len(points)))
        self.moving = [k for k, flag in enumerate(moving) if flag]
        first = self.moving[0] if self.moving else len(points)
        fixed = [k for k in range(first, len(points)) if not moving[k]]
        with torch.no_grad():
            behind = coverage(list(points[:first]), width, height, ids=ids[:first], contours=contours[:first])
            self.backdrop = composite(behind, fills[:first], background)
            self._fixed = coverage([points[k] for k in fixed], width, height, ids=[ids[k] for k in fixed],
                                   contours=[contours[k] for k in fixed])
        self._picks: list = [None] * len(points)
        for j, k in enumerate(fixed):
            self._picks[k] = (0, j)
        for j, k in enumerate(self.moving):
            self._picks[k] = (1, j)
        self._ids, self._contours = [ids[k] for k in self.moving], [contours[k] for k in self.moving]
        self.width, self.height = width, height

    def coverage(self, moving_points: Sequence[torch.Tensor]) -> Coverage:
        """The scene's coverage with the moving paths at ``moving_points`` (in their order)."""
        moved = coverage(list(moving_points), self.width, self.height, ids=self._ids, contours=self._contours)
        return join([self._fixed, moved], self._picks)


class _Over(torch.autograd.Function):
    """Composite coverage blocks back to front over a background, 'over' rule.

    The walk over the paths is bound by the cost of launching many small operations, not
    by arithmetic: the per-path sums of the way back are stacked once at the end instead
    of written one by one. The forward pass keeps only the image under each path; its
    opacity is recomputed on the way back (Stage I holds many composites of large boxes,
    and keeping both cost 40 MB of peak memory at 512 px).
    """

    @staticmethod
    def forward(ctx, values, colours, alphas, background, boxes, offsets):
        image = background.clone()
        blocks = []
        for k, (x0, y0, x1, y1) in enumerate(boxes):
            if x1 <= x0 or y1 <= y0:
                continue
            h, w = y1 - y0, x1 - x0
            a = values[offsets[k]: offsets[k] + h * (w + 1)].view(h, w + 1)[:, :w, None] * alphas[k]
            crop = image[y0:y1, x0:x1]
            blocks.append((k, crop.clone()))  # I_(k-1); the opacity is recomputed, not kept
            crop.lerp_(colours[k], a)  # crop (1 - a) + a c in one kernel
        ctx.save_for_backward(values, alphas, colours)
        ctx.blocks, ctx.boxes, ctx.offsets = blocks, boxes, offsets
        return image

    @staticmethod
    def backward(ctx, grad_image):
        values, alphas, colours = ctx.saved_tensors
        grad = grad_image.clone()
        grad_values = torch.zeros_like(values)
        drawn, per_alpha, per_colour = [], [], []
        for k, below in reversed(ctx.blocks):
            x0, y0, x1, y1 = ctx.boxes[k]
            h, w = y1 - y0, x1 - x0
            start = ctx.offsets[k]
            g = grad[y0:y1, x0:x1]
            cov = values[start: start + h * (w + 1)].view(h, w + 1)[:, :w]
            a = cov[..., None] * alphas[k]
            grad_a = (g * (colours[k] - below)).sum(-1)  # dI/d(alpha_k) = T_k (c_k - I_(k-1))
            torch.mul(grad_a, alphas[k], out=grad_values[start: start + h * (w + 1)].view(h, w + 1)[:, :w])
            drawn.append(k)
            per_alpha.append((grad_a * cov).sum())
            per_colour.append((g * a).sum((0, 1)))  # dI/dc_k = T_k a_k
            g.addcmul_(g, a, value=-1.0)  # g (1 - a)
        grad_colours = torch.zeros_like(colours)
        grad_alphas = torch.zeros_like(alphas)
        if drawn:
            index = torch.tensor(drawn, device=values.device)
            grad_colours.index_copy_(0, index, torch.stack(per_colour))
            grad_alphas.index_copy_(0, index, torch.stack(per_alpha))
        ctx.blocks = None
        return grad_values, grad_colours, grad_alphas, grad, None, None


def depth_levels(boxes: Sequence[tuple[int, int, int, int]]) -> list[int]:
    """For boxes (x0, y0, x1, y1) in drawing order, the level of each: 0, or one more than
    the highest level of the earlier boxes it overlaps. Boxes of one level never overlap,
    so their paths composite in any order, all at once; every overlapping pair keeps its
    order."""
    import numpy as np

    if not boxes:
        return []
    b = np.asarray(boxes)
    overlap = ((b[:, None, 0] < b[None, :, 2]) & (b[None, :, 0] < b[:, None, 2])
               & (b[:, None, 1] < b[None, :, 3]) & (b[None, :, 1] < b[:, None, 3]))
    overlap = np.triu(overlap, 1)  # [k, j]: k before j
    level = np.zeros(len(b), np.int64)
    while True:  # longest chains of overlaps: one pass per level at most
        deeper = np.where(overlap, level[:, None] + 1, 0).max(0)
        if np.array_equal(deeper, level):
            return level.tolist()
        level = deeper


class _OverByLevel(torch.autograd.Function):
    """What ``_Over`` computes, walking depth levels (``depth_levels``) instead of paths:
    the paths of a level cover disjoint boxes, so each level is one gather, one lerp and
    one scatter over all its pixels. For many small paths that is a few launches where
    the path-by-path walk makes a dozen per path."""

    @staticmethod
    def forward(ctx, values, colours, alphas, background, boxes, offsets):
        height, width, channels = background.shape
        device = values.device
        drawn = [k for k, (x0, y0, x1, y1) in enumerate(boxes) if x1 > x0 and y1 > y0]
        level = depth_levels([boxes[k] for k in drawn])
        order = sorted(range(len(drawn)), key=lambda i: (level[i], i))
        paths = [drawn[i] for i in order]
        # Each pixel of each drawn path's box, grouped by level: its place in the coverage
        # buffer (which skips each row's scratch value) and on the canvas.
        x0, y0, x1, y1 = torch.tensor([boxes[k] for k in paths], device=device).unbind(1)
        w = x1 - x0
        per_path = torch.stack([w, torch.tensor([offsets[k] for k in paths], device=device), x0, y0], 1)
        areas = (y1 - y0) * w
        path, rank = _enumerate(areas)
        pw, poffset, px0, py0 = per_path.index_select(0, path).unbind(1)
        row = torch.div(rank, pw, rounding_mode="floor")
        column = rank - row * pw
        entry = poffset + row * (pw + 1) + column
        pixel = (py0 + row) * width + px0 + column
        owner = torch.tensor(paths, device=device).index_select(0, path)
        alpha = alphas.index_select(0, owner)
        opacity = values.index_select(0, entry) * alpha
        colour = colours.index_select(0, owner)
        counts = [0] * (max(level) + 1)  # pixels per level
        for i, area in zip(order, areas.tolist()):
            counts[level[i]] += area
        image = background.reshape(-1, channels).clone()
        below = image.new_empty(pixel.shape[0], channels)
        start = 0
        for count in counts:
            span = slice(start, start + count)
            torch.index_select(image, 0, pixel[span], out=below[span])
            image.index_copy_(0, pixel[span], below[span].lerp(colour[span], opacity[span, None]))
            start += count
        ctx.save_for_backward(values, entry, pixel, owner, alpha, opacity, colour, below)
        ctx.counts, ctx.paths, ctx.shape = counts, len(boxes), (height, width, channels)
        return image.view(height, width, channels)

    @staticmethod
    def backward(ctx, grad_image):
        values, entry, pixel, owner, alpha, opacity, colour, below = ctx.saved_tensors
        height, width, channels = ctx.shape
        grad = grad_image.reshape(-1, channels).clone()
        reached = torch.empty_like(below)  # the gradient that reaches each pixel's path
        end = pixel.shape[0]
        for count in reversed(ctx.counts):
            span = slice(end - count, end)
            g = torch.index_select(grad, 0, pixel[span], out=reached[span])
            grad.index_copy_(0, pixel[span], torch.addcmul(g, g, opacity[span, None], value=-1.0))  # g (1 - a)
            end -= count
        # dI/d(alpha_k) = T_k (c_k - I_(k-1)); dI/dc_k = T_k a_k.
        grad_opacity = (reached * (colour - below)).sum(-1)
        grad_values = torch.zeros_like(values).index_copy_(0, entry, grad_opacity * alpha)
        grad_alphas = values.new_zeros(ctx.paths).index_add_(0, owner, grad_opacity * values.index_select(0, entry))
        grad_colours = values.new_zeros(ctx.paths, channels).index_add_(0, owner, reached * opacity[:, None])
        return grad_values, grad_colours, grad_alphas, grad.view(height, width, channels), None, None


def _colours_and_base(fills: torch.Tensor, background, box: tuple[int, int, int, int]):
    """The colours that ``fills`` (clamped to [0, 1]) paint with and the canvas they are
    painted over inside ``box``: the first C channels of RGB over ``background`` (a colour
    (C,) or an image (H, W, C)), or premultiplied RGBA over transparency with
    ``background=None``."""
    x0, y0, x1, y1 = box
    if background is None:
        return torch.cat([fills[:, :3], torch.ones_like(fills[:, :1])], dim=1), fills.new_zeros(y1 - y0, x1 - x0, 4)
    background = torch.as_tensor(background, dtype=fills.dtype, device=fills.device)
    channels = background.shape[-1]
    base = background.expand(y1 - y0, x1 - x0, channels) if background.ndim == 1 else background[y0:y1, x0:x1]
    return fills[:, :channels], base


def composite(cov: Coverage, fills: torch.Tensor, background: torch.Tensor | None) -> torch.Tensor:
    """Composite paths (fills (P, 4) RGBA, clamped to [0, 1]) over ``background``.

    ``background`` is an RGB colour (3,) or image (H, W, 3) in [0, 1]: the result is RGB
    (H, W, 3). A background of fewer channels C, (C,) or (H, W, C), composites only the
    first C (C = 1: a grey level, e.g. the light a stack of dark glazes lets through).
    With ``background=None`` the canvas starts transparent and the result is premultiplied
    RGBA (H, W, 4).
    """
    fills = fills.clamp(0.0, 1.0)
    colours, base = _colours_and_base(fills, background, (0, 0, cov.width, cov.height))
    if not cov.boxes:
        return base.clone()
    areas = [(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in cov.boxes if x1 > x0 and y1 > y0]
    over = _OverByLevel if areas and sum(areas) <= LEVEL_AREA * len(areas) else _Over
    return over.apply(cov.values, colours, fills[:, 3], base.contiguous(), cov.boxes, cov.offsets)


def cover(cov: Coverage, fills: torch.Tensor) -> torch.Tensor:
    """How much of each pixel the paths hide, (H, W) in [0, 1]: 1 - the product over paths
    of (1 - coverage x opacity). It is the alpha channel of ``composite(cov, fills, None)``,
    composited as one channel instead of four: white paths over black."""
    white = torch.cat([torch.ones_like(fills[:, :3]), fills[:, 3:4]], dim=1)
    return composite(cov, white, fills.new_zeros(cov.height, cov.width, 1))[..., 0]


def composite_box(cov: Coverage, fills: torch.Tensor, background, box: tuple[int, int, int, int]) -> torch.Tensor:
    """What ``composite`` gives inside ``box`` (x0, y0, x1, y1), without gradients, walking
    only the paths whose boxes meet it: (y1 - y0, x1 - x0, 3), or 4 channels with
    ``background=None``. The pixels are those of the whole composite, bit for bit."""
    x0, y0, x1, y1 = box
    with torch.no_grad():
        fills = fills.clamp(0.0, 1.0)
        colours, image = _colours_and_base(fills, background, box)
        image = image.clone()
        for k, (a0, b0, a1, b1) in enumerate(cov.boxes):
            left, top, right, bottom = max(x0, a0), max(y0, b0), min(x1, a1), min(y1, b1)
            if right <= left or bottom <= top:
                continue
            a = cov.crop(k)[top - b0:bottom - b0, left - a0:right - a0, None] * fills[k, 3]
            image[top - y0:bottom - y0, left - x0:right - x0].lerp_(colours[k], a)
        return image


def removal_change(cov: Coverage, fills: torch.Tensor, background, k: int) -> float:
    """How much the composite of ``cov`` changes when its path ``k`` is left out: the sum of
    absolute differences over pixels and channels ([0, 1] colours), 0 for a path not drawn.
    Only path ``k``'s box can change, so only it is composited, twice."""
    box = cov.boxes[k]
    if box[2] <= box[0] or box[3] <= box[1]:
        return 0.0
    keep = [j != k for j in range(len(cov.boxes))]
    change = composite_box(cov, fills, background, box) - composite_box(cov.only(keep), fills, background, box)
    return float(change.abs().double().sum())


def render(points: Sequence[torch.Tensor], fills: torch.Tensor | Sequence[torch.Tensor], width: int, height: int,
           background=(1.0, 1.0, 1.0), fill_rule: str = "nonzero", ids: Sequence | None = None,
           contours: Sequence | None = None) -> torch.Tensor:
    """Render closed paths (back to front) to an (H, W, 3) image in [0, 1].

    ``points``: per path a (3S, 2) tensor in pixels; ``fills``: (P, 4) RGBA in [0, 1] (or a
    list of (4,) tensors). See ``composite`` for ``background``.
    """
    points = list(points)
    if not isinstance(fills, torch.Tensor):
        fills = torch.stack(list(fills)) if len(fills) else torch.zeros(0, 4)
    if len(points) != fills.shape[0]:
        raise ValueError(f"{len(points)} paths but {fills.shape[0]} fills")
    if not torch.isfinite(fills).all():
        bad = int((~torch.isfinite(fills)).any(1).nonzero()[0])
        raise ValueError(f"path {ids[bad] if ids is not None else bad}: fill contains NaN or infinity")
    cov = coverage(points, width, height, fill_rule, ids, contours)
    return composite(cov, fills, background)


def render_scene(scene, background=(1.0, 1.0, 1.0), fill_rule: str = "nonzero", paths=None) -> torch.Tensor:
    """Render a ``vector.scene.Scene`` (or the subset ``paths`` of it) to (H, W, 3)."""
    paths = scene.paths if paths is None else paths
    fills = torch.stack([p.fill for p in paths]) if paths else torch.zeros(0, 4, device=torch.as_tensor(background).device)
    return render([p.points for p in paths], fills, scene.width, scene.height, background, fill_rule,
                  ids=[p.id for p in paths], contours=[p.contours for p in paths])


def render_layers(scene, background=(1.0, 1.0, 1.0), fill_rule: str = "nonzero") -> list[torch.Tensor]:
    """Renders of the accumulated layers: [layer 0, layers 0-1, ...], each (H, W, 3)."""
    with torch.no_grad():
        return [render_scene(scene, background, fill_rule, [p for p in scene.paths if p.layer <= layer])
                for layer in scene.layers()]


def scene_masks(scene, fill_rule: str = "nonzero"):
    """Each path's coverage >= 0.5 as a boolean numpy array (P, H, W)."""
    import numpy as np

    if not len(scene):
        return np.zeros((0, scene.height, scene.width), bool)
    with torch.no_grad():
        return scene_coverage(scene, fill_rule).masks().numpy() >= 0.5


def scene_coverage(scene, fill_rule: str = "nonzero") -> Coverage:
    """Per-path coverage of a scene's paths, in scene order."""
    return coverage([p.points for p in scene.paths], scene.width, scene.height, fill_rule, [p.id for p in scene.paths],
                    [p.contours for p in scene.paths])

"""Object-level masks without weights: the region scale-space, flat segments, the plain
background left to the background path."""
from __future__ import annotations

import numpy as np
import torch

from stages.color import DominantColour, quantise
from stages.images import plain_background
from stages.layer_masks import LayerMasks
from stages.masks import pack
from stages.segment import FlatSegmenter, absorb_regions, load_masks
from stages.simplify import RegionSimplifier
from vector.geometry import polygon_to_points
from vector.scene import Scene

SIZE = 128
yy, xx = np.mgrid[:SIZE, :SIZE]


def disc(cy, cx, r):
    return (yy + 0.5 - cy) ** 2 + (xx + 0.5 - cx) ** 2 < r * r


def face_image() -> np.ndarray:
    """A face on white: a large yellow disc with two dark eyes and a mouth bar, and a blue
    wing split in two by a thin dark vein."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    image[disc(50, 50, 36)] = (0.95, 0.8, 0.2)
    image[disc(40, 36, 5) | disc(40, 64, 5)] = (0.15, 0.1, 0.1)
    image[(yy >= 62) & (yy < 66) & (xx >= 36) & (xx < 64)] = (0.6, 0.2, 0.1)
    wing = (yy >= 96) & (yy < 124) & (xx >= 20) & (xx < 110)
    image[wing] = (0.3, 0.6, 0.95)
    image[wing & (np.abs(xx - 64) <= 1)] = (0.1, 0.2, 0.4)
    return image


def test_absorbing_gives_thin_and_small_regions_to_their_neighbours():
    labels = np.zeros((40, 40), np.int64)
    labels[:, 20:] = 1
    labels[:, 19:21] = 2          # a vein two pixels wide between 0 and 1
    labels[5:9, 5:9] = 3          # a small square inside 0
    out = absorb_regions(labels, min_radius=2.0, min_area=20)
    assert len(np.unique(out)) == 2
    assert len(np.unique(out[5:9, 5:9])) == 1 and out[6, 6] == out[0, 0]   # the square went into its surround
    assert out[20, 19] == out[20, 0] and out[20, 20] == out[20, 39]        # the vein split between its sides
    np.testing.assert_array_equal(absorb_regions(labels, 0.0, 0.0) == 2, labels == 2)  # nothing to absorb


def test_small_regions_go_whole_to_the_neighbour_of_nearest_colour():
    """A blue face with a mouth of four white and grey bars, each too small for the level, the
    mouth not: the bars make one mouth; by nearest pixel they would vanish into the face."""
    image = np.zeros((40, 40, 3), np.float32)
    image[:] = (0.3, 0.6, 0.9)
    labels = np.zeros((40, 40), np.int64)
    for k in range(4):
        labels[20:30, 8 + 6 * k: 14 + 6 * k] = k + 1          # 60 px each, 240 together
        image[20:30, 8 + 6 * k: 14 + 6 * k] = (0.95, 0.95, 0.95) if k % 2 == 0 else (0.8, 0.84, 0.87)
    out = absorb_regions(labels, 0.0, 100, image)
    mouth = labels > 0
    assert len(np.unique(out[mouth])) == 1 and out[25, 10] != out[0, 0]
    assert len(np.unique(absorb_regions(labels, 0.0, 100))) == 1       # by nearest pixel: all face
    lone = absorb_regions(np.where(labels == 1, 1, 0), 0.0, 100, image)  # one bar alone joins the face
    assert len(np.unique(lone)) == 1


def test_region_levels_nest_and_the_coarsest_holds_whole_objects():
    image = face_image()
    simplifier = RegionSimplifier()
    partitions = simplifier.partitions(image)
    for fine, coarse in zip(partitions, partitions[1:]):
        # A fine region lies in one coarse region, but for what an absorbed region gives to
        # each of its neighbours: nearly every pixel is in its region's main coarse region.
        pairs, counts = np.unique(np.stack([fine.ravel(), coarse.ravel()]), axis=1, return_counts=True)
        main = sum(counts[pairs[0] == region].max() for region in np.unique(pairs[0]))
        assert main >= 0.97 * fine.size
    top = partitions[-1]
    face = disc(50, 50, 35)
    assert len(np.unique(top[face])) == 1          # eyes and mouth went into the face
    wing = (yy >= 97) & (yy < 123) & (xx >= 21) & (xx < 109)
    assert len(np.unique(top[wing])) == 1          # the vein went, the two halves are one wing
    assert len(np.unique(partitions[0][disc(40, 36, 3)])) == 1 and partitions[0][40, 36] != partitions[0][50, 50]
    levels = simplifier.run(image={"image": image})["levels"]
    assert levels.shape == (5,) + image.shape      # L0, the fine partition and three coarser levels
    masks = FlatSegmenter(min_area=100).run(levels={"levels": levels})
    stack = load_masks(masks)
    whole = disc(50, 50, 36)
    best = max(((m & whole).sum() / (m | whole).sum()) for m in stack)
    assert best > 0.95                              # one mask is the whole face


def test_flat_segments_are_the_pieces_of_one_colour():
    image = np.zeros((32, 32, 3), np.float32)
    image[:, 16:] = 0.5
    image[4:8, 4:8] = 0.5              # the same colour, elsewhere: another piece
    masks = load_masks(FlatSegmenter(min_area=4).run(image={"image": image}))
    assert sorted(int(m.sum()) for m in masks) == [16, 512, 512]   # holes filled: the left half is whole


def test_flat_segments_give_anti_aliased_seams_to_their_neighbours():
    """A red square on white, ringed by a 1 px strip of anti-aliased pink, and a red bar 6 px
    wide: the strip is no mask of its own, and its pixels go to the square or the white."""
    image = np.ones((64, 64, 3), np.float32)
    image[10:41, 10:41] = (1.0, 0.6, 0.6)
    image[11:40, 11:40] = (0.9, 0.1, 0.1)
    image[50:56, 8:60] = (0.9, 0.1, 0.1)
    seams = load_masks(FlatSegmenter(min_area=40).run(image={"image": image}))
    assert sorted(int(m.sum()) for m in seams) == [312, 29 * 29, 31 * 31, 64 * 64]  # the strip is a mask (filled)
    kept = load_masks(FlatSegmenter(min_area=40, min_radius=8).run(image={"image": image}))  # 1 px at 64
    areas = sorted(int(m.sum()) for m in kept)
    assert len(kept) == 3 and areas[0] == 312     # the bar stays, 6 px wide
    square = next(m for m in kept if 29 * 29 <= m.sum() <= 31 * 31)
    assert square[11:40, 11:40].all() and not square[:9].any()     # the square took its side of the strip
    assert (square | next(m for m in kept if m.sum() == 64 * 64)).all()


def test_plain_background_is_the_border_colour_connected_to_the_border():
    image = face_image()
    background = plain_background(image, 0.1)
    assert background[0, 0] and background[-1, -1] and not background[50, 50] and not background[40, 36]
    white_inside = image.copy()
    ring = disc(50, 50, 20) & ~disc(50, 50, 14)
    white_inside[disc(50, 50, 20)] = (0.2, 0.2, 0.2)
    white_inside[disc(50, 50, 14)] = 1.0          # white, but enclosed: not background
    assert not plain_background(white_inside, 0.1)[50, 50] and not ring[50, 50]
    noisy = np.random.default_rng(0).random((SIZE, SIZE, 3)).astype(np.float32)
    assert not plain_background(noisy, 0.1).any()  # no colour dominates the border


def test_on_a_transparent_input_the_background_is_what_is_clear_and_reaches_the_border():
    """A face on a clear canvas with an opaque white dress along the bottom edge, all
    composited over white: by colour the dress is background, by alpha an object. A clear
    hole in the face is background though the face encloses it (by colour alone it is not),
    a clear seam a pixel wide is not."""
    image = face_image()
    alpha = (np.abs(image - 1.0).max(-1) > 0).astype(np.float32)  # what is drawn is opaque
    dress = (yy >= 90) & (xx >= 30) & (xx < 98)
    image[dress], alpha[dress] = 1.0, 1.0
    hole, seam = disc(50, 50, 3), (yy == 72) & (xx >= 40) & (xx < 60)
    image[hole | seam], alpha[hole | seam] = 1.0, 0.0
    fringe = disc(50, 50, 37) & ~disc(50, 50, 36)  # clear, but tinted by the face: a ramp Stage II mends
    image[fringe], alpha[fringe] = (0.97, 0.85, 0.5), 0.3
    by_colour, by_alpha = plain_background(image, 0.1), plain_background(image, 0.1, alpha=alpha)
    assert by_colour[dress].all() and not by_alpha[dress].any()
    white_clear = (alpha < 0.5) & (np.abs(image - 1.0).max(-1) == 0) & ~seam
    assert by_alpha[white_clear].all() and by_alpha[hole].all() and not by_colour[hole].any()
    assert not by_alpha[seam].any() and not by_alpha[alpha >= 0.5].any()
    assert not by_alpha[fringe].any() and not by_colour[fringe].any()


def test_a_transparent_inputs_background_is_its_clear_area_though_shapes_hold_the_border():
    """A tram on a clear canvas: a grey wire across the top, the red body and a grey rail
    run from edge to edge, so grey holds the corners and red most of the border. The
    background is what is clear, white as it was composited, not the corners' grey."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    wire, body, rail = yy < 8, (yy >= 40) & (yy < 100), yy >= 120
    image[wire | rail], image[body] = (0.9, 0.91, 0.91), (0.87, 0.18, 0.27)
    alpha = (wire | body | rail).astype(np.float32)
    assert np.array_equal(plain_background(image, 0.1, alpha=alpha), alpha == 0)


def test_on_a_transparent_input_white_parts_the_segmenter_merged_with_the_background_are_shapes():
    """A barber pole on a clear canvas: an opaque white pole whose sides touch the clear
    white around it, crossed by two red stripes. By colour, a segmenter makes the white
    stripes one region with the background (the coarse levels of an emoji's barber pole
    do); alpha tells them apart, so each white stripe is a layered mask of its own. Without
    alpha, nothing covers them."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    pole = (yy >= 16) & (yy < 112) & (xx >= 44) & (xx < 84)
    red = pole & (((yy >= 40) & (yy < 56)) | ((yy >= 72) & (yy < 88)))
    image[red] = (0.87, 0.18, 0.27)
    alpha = pole.astype(np.float32)
    white = [pole & (yy >= a) & (yy < b) for a, b in ((16, 40), (56, 72), (88, 112))]
    stripes = _pieces_of(red)
    segmented = {"masks": pack(np.stack([~red, *stripes])), "mask_level": np.zeros(3, np.int64), "canvas": [SIZE, SIZE]}

    def layered(alpha):
        return load_masks(LayerMasks(plain_background=0.1, same_colour=0.1, min_area=100, rim_radius=6.0).run(
            masks=segmented, image={"image": image, "alpha": alpha}))

    kept = layered(alpha)
    assert len(kept) == 6 and all(_best_iou(kept, shape)[0] == 1 for shape in white + stripes)
    without = layered(None)
    assert len(without) == 3 and not without[1:][:, pole & ~red].any()


def _pieces_of(mask: np.ndarray) -> list[np.ndarray]:
    from scipy import ndimage

    labels, count = ndimage.label(mask)
    return [labels == k + 1 for k in range(count)]


def test_a_pale_flat_shape_on_white_is_not_background():
    """A wing of #F5F8FA on white lies within the tolerance of the border's colour; a flat
    patch of it is a shape. A line of that colour one pixel wide (an anti-aliased edge) and
    a shade within SAME_SHADE of white stay background."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    wing, ramp, shade = disc(40, 40, 20), (yy == 90) & (xx >= 10) & (xx < 110), disc(100, 100, 12) & ~(yy == 90)
    image[wing | ramp] = np.array([0xF5, 0xF8, 0xFA]) / 255
    image[shade] = 0.985
    assert (np.linalg.norm(image[wing] - 1, axis=-1) < 0.1).all()
    background = plain_background(image, 0.1)
    assert not background[wing].any() and background[ramp].all() and background[shade].all()
    assert background[~wing].all()


def test_a_button_along_the_whole_border_is_an_object_in_front_of_the_white_corners():
    """A blue square with rounded corners fills the canvas to its edges: blue holds most of
    the border, yet the four white corners are the background, and the square an object."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    corner = 16
    square = np.ones((SIZE, SIZE), bool)
    for cy, cx in ((corner, corner), (corner, SIZE - corner), (SIZE - corner, corner), (SIZE - corner, SIZE - corner)):
        outside = ((yy < corner) if cy == corner else (yy >= SIZE - corner)) & ((xx < corner) if cx == corner else (xx >= SIZE - corner))
        square &= ~(outside & ~disc(cy, cx, corner))
    image[square] = (0.2, 0.5, 0.8)
    background = plain_background(image, 0.1)
    assert background[0, 0] and background[-1, -1] and np.array_equal(background, ~square)
    grain = np.random.default_rng(0).normal(0, 0.01, image.shape).astype(np.float32)
    photo = plain_background(np.clip(image + grain, 0, 1), 0.1)
    assert photo[SIZE // 2, 0] and not photo[0, 0]  # not flat: the border's commonest colour


def test_layering_leaves_the_background_to_the_background_path():
    image = face_image()
    face, white = disc(50, 50, 36), plain_background(image, 0.1)
    segmented = {"masks": pack(np.stack([white, face])), "mask_level": np.zeros(2, np.int64), "canvas": [SIZE, SIZE]}
    kept = load_masks(LayerMasks(plain_background=0.1).run(masks=segmented, image={"image": image}))
    assert len(kept) == 2 and np.array_equal(kept[1], face)          # the full canvas, then the face
    assert len(load_masks(LayerMasks().run(masks=segmented, image={"image": image}))) == 3  # off: white drawn again
    # A mask that spills onto the background (a coarse level filled a gap) loses the spill.
    spilled = disc(50, 50, 44)
    segmented = {"masks": pack(spilled[None]), "mask_level": np.zeros(1, np.int64), "canvas": [SIZE, SIZE]}
    kept = load_masks(LayerMasks(plain_background=0.1).run(masks=segmented, image={"image": image}))
    assert np.array_equal(kept[1], spilled & ~white) and (kept[1] & face).sum() == (spilled & face).sum()


def test_a_face_filling_most_of_the_canvas_is_an_object_not_a_copy_of_the_background():
    """An emoji's face covers 78 % of its canvas: more than ``duplicate_iou`` of the full-canvas
    mask. On a plain background it is still an object (the paper's rule, with no plain
    background, takes it for the background and drops it)."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    face, eye = disc(64, 64, 64), disc(50, 44, 6)
    image[face], image[eye] = (0.95, 0.8, 0.2), (0.15, 0.1, 0.1)
    assert face.sum() > 0.7 * face.size
    segmented = {"masks": pack(np.stack([face, eye])), "mask_level": np.zeros(2, np.int64), "canvas": [SIZE, SIZE]}
    out = LayerMasks(plain_background=0.1).run(masks=segmented, image={"image": image})
    kept = load_masks(out)
    assert len(kept) == 3 and np.array_equal(kept[1], face) and out["mask_layer"].tolist() == [0, 1, 2]
    kept = load_masks(LayerMasks().run(masks=segmented, image={"image": image}))
    assert len(kept) == 2 and np.array_equal(kept[1], eye)  # off: the face is dropped as the background


def test_what_the_background_cut_leaves_under_min_area_is_left_out():
    # A rim just outside the face (the anti-aliased edge a fine level keeps) mostly lies on
    # the plain background; the few pixels the cut leaves of it are not a shape.
    image = face_image()
    white = plain_background(image, 0.1)
    rim = disc(50, 50, 38) & ~disc(50, 50, 35)
    left = int((rim & ~white).sum())
    assert 0 < left < 0.8 * rim.sum()  # the cut happens, the 80 % rule alone keeps it
    segmented = {"masks": pack(rim[None]), "mask_level": np.zeros(1, np.int64), "canvas": [SIZE, SIZE]}
    scale = (SIZE / 512) ** 2
    kept = load_masks(LayerMasks(plain_background=0.1, min_area=(left + 1) / scale).run(masks=segmented, image={"image": image}))
    assert len(kept) == 1  # the full canvas alone
    kept = load_masks(LayerMasks(plain_background=0.1, min_area=left / scale).run(masks=segmented, image={"image": image}))
    assert len(kept) == 2 and kept[1].sum() == left
    # A mask the background does not touch keeps any size.
    eye = disc(40, 36, 5)
    segmented = {"masks": pack(eye[None]), "mask_level": np.zeros(1, np.int64), "canvas": [SIZE, SIZE]}
    kept = load_masks(LayerMasks(plain_background=0.1, min_area=10 * eye.sum() / scale).run(masks=segmented, image={"image": image}))
    assert len(kept) == 2


def test_a_thin_rim_the_background_cut_leaves_is_left_out():
    # A coarse level's band around the face's edge: more of it lies on the background than
    # on the face, and the cut leaves a strip 3 px wide inside the face's own edge.
    image = face_image()
    white = plain_background(image, 0.1)
    band = disc(50, 50, 40) & ~disc(50, 50, 33)
    assert (band & white).sum() > (band & ~white).sum()

    def kept(mask, rim_radius):
        segmented = {"masks": pack(mask[None]), "mask_level": np.zeros(1, np.int64), "canvas": [SIZE, SIZE]}
        return load_masks(LayerMasks(plain_background=0.1, rim_radius=rim_radius).run(masks=segmented, image={"image": image}))

    rim = 12.0  # px at 512: 3 px on this canvas
    assert len(kept(band, rim)) == 1                     # the full canvas alone
    assert len(kept(band, 0.0)) == 2                     # off: the strip is a mask
    assert len(kept(band, 4.0)) == 2                     # a strip wider than the rule
    # A thin mask the cut took less than half of keeps its place (a whisker over the edge) ...
    whisker = disc(50, 50, 37) & ~disc(50, 50, 33)
    assert 0 < (whisker & white).sum() < (whisker & ~white).sum()
    assert len(kept(whisker, rim)) == 2
    # ... and so does a wide one the cut took most of (a level that filled the face's surroundings).
    spilled = disc(36, 50, 56)
    assert (spilled & white).sum() > (spilled & ~white).sum() and len(kept(spilled, rim)) == 2
    # Reaching the wing too, the cut leaves the face and a strip of the wing: no one shape.
    assert len(kept(disc(50, 50, 56), rim)) == 1


def test_a_shapes_rim_from_a_finer_level_joins_the_shape():
    # A coarse level drew the face 2 px inside its true edge; a finer level's mask is the
    # strip between, of the face's colour. The strip is the face's own edge, not a part.
    image = face_image()
    coarse, rim = disc(50, 50, 34), disc(50, 50, 36) & ~disc(50, 50, 34)
    eye = disc(40, 36, 5)

    def layered(extra, rim_radius=6.0, picture=image):
        stack = np.stack([coarse, *extra])
        segmented = {"masks": pack(stack), "mask_level": np.arange(len(stack)), "canvas": [SIZE, SIZE]}
        out = LayerMasks(plain_background=0.1, same_colour=0.1, rim_radius=rim_radius).run(
            masks=segmented, image={"image": picture})
        return load_masks(out)

    kept = layered([rim, eye])
    assert len(kept) == 3 and np.array_equal(kept[1], coarse | rim)  # the face, whole, and its eye
    assert np.array_equal(kept[2], eye)                              # a part of another colour stays
    assert len(layered([rim, eye], rim_radius=0.0)) == 4             # off: the strip is a mask
    # A strip of another colour (an outline drawn round the face) is a part of its own.
    outlined = image.copy()
    outlined[rim] = (0.4, 0.2, 0.1)
    assert len(layered([rim], picture=outlined)) == 3


def test_background_path_takes_the_plain_background_colour():
    # A purple object covers most of a white canvas; the background path shows only at
    # a thin margin behind a second full-size path, so the visible rule would pick purple.
    image = np.ones((64, 64, 3), np.float32)
    image[6:58, 6:58] = (0.5, 0.2, 0.6)
    scene = Scene(64, 64)
    scene.append(polygon_to_points([[-1, -1], [65, -1], [65, 65], [-1, 65]]), [0, 0, 0, 1], layer=0)
    scene.append(polygon_to_points([[2, 2], [62, 2], [62, 62], [2, 62]]), [0, 0, 0, 1], layer=1)
    quantised = image
    labels = (image[..., 0] < 0.9).astype(np.int64)
    palette = np.array([[1.0, 1.0, 1.0], [0.5, 0.2, 0.6]])
    DominantColour(plain_background=0.1).fit(scene, image, quantised, labels, palette)
    assert torch.allclose(scene.paths[0].fill[:3], torch.ones(3))
    DominantColour(plain_background=None, min_visible=0.5).fit(scene, image, quantised, labels, palette)
    assert not torch.allclose(scene.paths[0].fill[:3], torch.ones(3))


def test_on_flat_artwork_an_outline_shows_its_silhouette_colour():
    """A black silhouette (1) with white wool (2) in front: it shows only its outline, 16 % of
    it. On flat artwork the outline is its colour; in a photo (grain) all its pixels vote."""
    image = np.ones((64, 64, 3), np.float32)
    image[10:54, 10:54] = 0.0
    image[12:52, 12:52] = 1.0                             # white wool inside a 2 px black outline
    scene = Scene(64, 64)
    scene.append(polygon_to_points([[-1, -1], [65, -1], [65, 65], [-1, 65]]), [0, 0, 0, 1], layer=0)
    scene.append(polygon_to_points([[10, 10], [54, 10], [54, 54], [10, 54]]), [0, 0, 0, 1], layer=1)
    scene.append(polygon_to_points([[12, 12], [52, 12], [52, 52], [12, 52]]), [0, 0, 0, 1], layer=2)
    palette = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])

    def silhouette(picture, **settings):
        labels = (picture.mean(-1) < 0.5).astype(np.int64)
        DominantColour(**settings).fit(scene, picture, palette[labels], labels, palette)
        return scene.paths[1].fill[:3]

    assert torch.allclose(silhouette(image, flat_min_visible=0.1), torch.zeros(3))
    assert torch.allclose(silhouette(image), torch.ones(3))      # 0.25: all its pixels, mostly wool
    grain = np.random.default_rng(0).normal(0, 0.02, image.shape).astype(np.float32)
    assert torch.allclose(silhouette(np.clip(image + grain, 0, 1), flat_min_visible=0.1), torch.ones(3))


def test_on_a_photo_the_dominant_colours_are_fitted_by_mse():
    """A square shaded from dark to light red, most of its pixels dark: its dominant colour
    is the dark one. On a photo (grain) the fill is then fitted to the square's mean; flat
    artwork keeps the dominant colour."""
    from vector.raster import render_scene

    shade = np.where(np.arange(40) < 28, 0.3, 0.9).astype(np.float32)[None, :]
    image = np.ones((64, 64, 3), np.float32)
    image[12:52, 12:52] = 0.1
    image[12:52, 12:52, 0] = shade
    scene = Scene(64, 64)
    scene.append(polygon_to_points([[-1, -1], [65, -1], [65, 65], [-1, 65]]), [0, 0, 0, 1], layer=0)
    scene.append(polygon_to_points([[12, 12], [52, 12], [52, 52], [12, 52]]), [0, 0, 0, 1], layer=1)

    def fitted(picture, **settings):
        labels, palette = quantise(picture, 3, 0)
        DominantColour(**settings).fit(scene, picture, palette[labels], labels, palette)
        with torch.no_grad():
            error = float(((render_scene(scene).numpy() - picture) ** 2).mean())
        return scene.paths[1].fill[:3].clone(), error

    grain = np.clip(image + np.random.default_rng(0).normal(0, 0.02, image.shape), 0, 1).astype(np.float32)
    dominant, dominant_error = fitted(grain)
    mean, mean_error = fitted(grain, mse_iterations_photo=100, mse_lr=0.02)
    assert abs(float(dominant[0]) - 0.3) < 0.05
    assert abs(float(mean[0]) - float(grain[12:52, 12:52, 0].mean())) < 0.03 and mean_error < 0.8 * dominant_error
    flat, _ = fitted(image, mse_iterations_photo=100, mse_lr=0.02)
    assert abs(float(flat[0]) - 0.3) < 1e-3


def test_a_level_that_is_not_flat_is_segmented_by_felzenszwalb():
    from conftest import blocks_image

    photo = (blocks_image(64, seed=2) / 255.0).astype(np.float32)  # flat blocks under noise
    flat = FlatSegmenter(min_area=2000)  # 31 px at 64 px: the blocks survive, noise specks do not
    assert len(np.unique(flat.segment(photo)[0])) == len(np.unique(flat.fallback.segment(photo)[0]))
    masks = load_masks(flat.run(image={"image": photo}))
    colours = len(np.unique(np.round(photo * 255).reshape(-1, 3), axis=0))
    assert 2 <= len(masks) < colours / 50       # regions of the graph cut, not one per noisy colour
    assert min(int(m.sum()) for m in masks) >= 31


def test_nested_shapes_give_nested_masks_and_layers():
    image = face_image()
    levels = RegionSimplifier().run(image={"image": image})
    layered = LayerMasks(plain_background=0.1).run(masks=FlatSegmenter(min_area=100).run(levels=levels),
                                                   image={"image": image})
    masks, layer = load_masks(layered), layered["mask_layer"]

    def layer_of(shape):
        best = max(range(len(masks)), key=lambda k: (masks[k] & shape).sum() / (masks[k] | shape).sum())
        assert (masks[best] & shape).sum() / (masks[best] | shape).sum() > 0.8
        return layer[best]

    face, eye = layer_of(disc(50, 50, 36)), layer_of(disc(40, 36, 5))
    assert 0 < face < eye                          # the whole face behind, its eye in front of it
    assert not (masks[1:] & plain_background(image, 0.1)).any()   # nothing redraws the background


def test_the_default_segmenter_gives_a_two_pixel_seam_to_its_neighbours_at_the_default_canvas():
    """At the default canvas a strip two pixels wide of in-between colour between two shapes
    (the anti-aliased seam of an oblique edge) is no mask, while a line four pixels wide, a
    stroke of the drawing, is one: a larger radius took such lines from the structure."""
    from hydra.utils import instantiate

    from layervec.api import compose

    cfg = compose()
    image = np.ones((cfg.canvas.size, cfg.canvas.size, 3), np.float32)
    image[40:200, 40:120] = (0.9, 0.1, 0.1)
    image[40:200, 120:122] = (0.6, 0.35, 0.5)   # the seam between the red and the blue
    image[40:200, 122:200] = (0.2, 0.3, 0.9)
    image[220:224, 40:200] = (0.1, 0.1, 0.1)   # a dark line
    segmenter = instantiate(cfg.segmenter)
    masks = load_masks(segmenter.run(image={"image": image}))
    assert not any(m[40:200, 120:122].all() and m.sum() <= 2 * 160 for m in masks)
    assert any(m[220:224, 40:200].all() and m.sum() == 4 * 160 for m in masks)
    red = next(m for m in masks if m[100, 60] and not m.all())
    assert red[100, 120] and not red[100, 121]    # the seam's pixels went to its sides


def test_a_mask_the_plain_background_cuts_apart_is_no_shape():
    """A sun on white: a disc and a ray apart from it. The white region, its enclosed holes
    filled as every flat mask's are, less the plain background is the disc and the ray
    together; as one mask a click on the disc would take the ray too."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    sun, ray = disc(64, 64, 30), (yy >= 100) & (yy < 120) & (xx >= 60) & (xx < 68)
    image[sun | ray] = (1.0, 0.7, 0.2)
    white = ~(sun | ray)   # filled: the full canvas
    levels = np.array([1, 0, 0], np.int64)
    segmented = {"masks": pack(np.stack([np.ones_like(white), sun, ray])), "mask_level": levels, "canvas": [SIZE, SIZE]}
    kept = load_masks(LayerMasks(plain_background=0.1).run(masks=segmented, image={"image": image}))
    assert len(kept) == 3
    assert np.array_equal(kept[1], sun) and np.array_equal(kept[2], ray)
    assert not any(m[64, 64] and m[110, 64] for m in kept[1:])


def _joined(image: np.ndarray, join_hidden: bool):
    """The layered masks (and their layers) of ``image``'s flat segments, with or without
    ``join_hidden``."""
    layered = LayerMasks(plain_background=0.1, same_colour=0.1, join_hidden=join_hidden).run(
        masks=FlatSegmenter(min_area=100).run(image={"image": image}), image={"image": image})
    return load_masks(layered), layered["mask_layer"]


def _best_iou(masks: np.ndarray, shape: np.ndarray) -> tuple[float, int]:
    """The best IoU of ``shape`` with a layered mask but the full-canvas one, and that mask's index."""
    scores = [(m & shape).sum() / (m | shape).sum() for m in masks[1:]]
    return float(max(scores)), int(np.argmax(scores)) + 1


def test_a_white_frame_on_a_black_sign_is_a_layer_though_what_it_encloses_is_black():
    """A sign: a black square on white, a white frame on it, a black panel inside the frame.
    The frame's mask (holes filled) is mostly the black panel; it is told from a piece of the
    square by the white it shows, not by its own median, and stays a layer between the two."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    sign, frame, panel = [(yy >= a) & (yy < b) & (xx >= a) & (xx < b) for a, b in ((16, 112), (32, 96), (40, 88))]
    image[sign] = 0.0
    image[frame] = 1.0
    image[panel] = 0.0
    masks, layer = _joined(image, True)
    scores = [_best_iou(masks, shape) for shape in (sign, frame, panel)]
    assert all(score > 0.95 for score, _ in scores)
    assert layer[scores[0][1]] < layer[scores[1][1]] < layer[scores[2][1]]


def test_a_face_cut_in_two_by_its_glasses_is_one_shape_behind_them():
    """A yellow face filling an emoji's canvas with a dark band across it, from border to
    border: the face shows as two pieces, which join into one disc behind the band (the face
    drawn whole, the band a layer in front), so that a click on either piece takes the whole
    face."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    face, band = disc(64, 64, 64), (yy >= 50) & (yy < 70)
    image[face] = (1.0, 0.8, 0.3)
    image[band] = (0.15, 0.17, 0.2)
    masks, layer = _joined(image, True)
    score, whole = _best_iou(masks, face)
    assert score > 0.97
    band_score, glasses = _best_iou(masks, band)
    assert band_score > 0.97 and layer[whole] < layer[glasses]
    assert _best_iou(masks, face & (yy < 50))[0] < 0.5 and _best_iou(masks, face & (yy >= 70))[0] < 0.6  # no pieces left
    assert _best_iou(_joined(image, False)[0], face)[0] < 0.7          # off: two pieces


def test_pieces_of_one_colour_are_not_joined_across_a_shape_around_them_or_the_background():
    """Two yellow eyes in a blue face (the face lies around them, not in front of them), two
    dark wheels apart on white (their hull would take the background between them), a jar's
    grey frame round its two white panels (the frame's mask holds them, and is mostly their
    colour), two yellow squares either side of a pole from border to border (it lies
    mostly outside their hull) and two dots at the ends of a long bar: no shape is joined."""
    image = np.ones((SIZE, SIZE, 3), np.float32)
    image[disc(40, 40, 30)] = (0.2, 0.3, 0.9)
    image[disc(32, 28, 9) | disc(32, 52, 9)] = (1.0, 0.8, 0.3)
    image[disc(100, 40, 14) | disc(100, 76, 14)] = (0.1, 0.1, 0.1)
    image[10:70, 80:122] = (0.8, 0.84, 0.87)
    image[14:66, 84:99] = image[14:66, 103:118] = (0.96, 0.97, 0.98)
    segments = load_masks(FlatSegmenter(min_area=100).run(image={"image": image}))
    rule = LayerMasks(plain_background=0.1, same_colour=0.1, join_hidden=True)
    assert rule.completions(segments, image, plain_background(image, 0.1)) == []
    joined, layer = _joined(image, True)
    plain, plain_layer = _joined(image, False)
    assert len(joined) == len(plain) and np.array_equal(joined, plain) and np.array_equal(layer, plain_layer)
    image = np.ones((SIZE, SIZE, 3), np.float32)
    image[40:60, 30:60] = image[40:60, 68:98] = (1.0, 0.8, 0.3)
    image[:, 60:68] = (0.1, 0.1, 0.1)
    segments = load_masks(FlatSegmenter(min_area=100).run(image={"image": image}))
    assert rule.completions(segments, image, plain_background(image, 0.1)) == []
    # Two dots at the ends of a long bar: their hull would add more than three times what they show.
    image = np.ones((SIZE, SIZE, 3), np.float32)
    image[56:72, 24:104] = (0.1, 0.1, 0.1)
    image[disc(64, 20, 8) | disc(64, 108, 8)] = (1.0, 0.8, 0.3)
    segments = load_masks(FlatSegmenter(min_area=100).run(image={"image": image}))
    assert rule.completions(segments, image, plain_background(image, 0.1)) == []

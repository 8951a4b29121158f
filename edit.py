"""Edit a layered SVG written by layervec (plain path-only SVGs work too).

    python edit.py select  SVG --at X,Y            # ids of the object under the point
    python edit.py recolor SVG --at X,Y --hue 40 [--saturation 1.2] [--lightness 0.05] -o OUT.svg
    python edit.py recolor SVG --id 12 --hue -30 -o OUT.svg
    python edit.py lod     SVG --layers 2 -o OUT.svg   # the first 2 layers
    python edit.py lod     SVG --paths 40 -o OUT.svg   # the first 40 paths

Points are in the SVG's pixel coordinates. The object is the front-most structure path
under the point (or the path ``--id``) and every path in front of it lying at least 85 %
inside it, less the objects nested in it and with the smaller shapes of its colour beside
it (the rules of ``vector.edit``); where no path covers the point, the background layer
(``select`` prints ``background``, ``recolor`` recolours it). Edits keep the layer groups
and the path ids.
Errors: one line, status 2.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):  # one line and status 2, as everywhere in layervec
        self.exit(2, f"error: {message} (see python edit.py -h)\n")


class EditError(Exception):
    pass


def _point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--at takes X,Y in pixels, got {text!r}") from None
    return x, y


def _load(path: Path):
    from vector.svg import from_svg

    if not path.is_file():
        raise EditError(f"{path} does not exist or is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise EditError(f"{path} is not an SVG (not text)") from None
    try:
        scene, background, rule = from_svg(text)
    except Exception as error:  # noqa: BLE001 - XML or unsupported SVG: both end here
        raise EditError(f"{path} cannot be read as a layered SVG: {str(error).splitlines()[0]}") from None
    if not len(scene):
        raise EditError(f"{path} holds no path to edit")
    return scene, background, rule


def _object(scene, args, rule, background=None):
    """The indices of the object chosen by ``--id`` or ``--at``; [] for the background layer."""
    from vector.edit import object_at, same_fill, select_object
    from vector.raster import scene_masks

    masks = scene_masks(scene, rule)
    if args.id is not None:
        index = next((k for k, p in enumerate(scene.paths) if p.id == args.id), None)
        if index is None:
            raise EditError(f"no path has id {args.id}")
        chosen = select_object(scene, index, masks=masks, nested=args.nested)
    elif args.at is None:
        raise EditError("give --at X,Y or --id N")
    else:
        try:
            chosen = object_at(scene, *args.at, masks=masks, nested=args.nested)
        except ValueError as error:
            raise EditError(str(error)) from None
        if not chosen and (background is None or args.same_fill):
            raise EditError(f"no path covers the point {args.at[0]:g},{args.at[1]:g}")
    return same_fill(scene, chosen, masks=masks, nested=args.nested) if args.same_fill else chosen


def _write(scene, background, rule, out: Path) -> None:
    from vector.svg import to_svg

    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(to_svg(scene, background, rule), encoding="utf-8")
    print(out)


def main(argv=None) -> int:
    parser = OneLineParser(description="Edit a layered SVG: select, recolor, level of detail.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in ("select", "recolor"):
        command = commands.add_parser(name)
        command.add_argument("svg", type=Path)
        command.add_argument("--at", type=_point, help="X,Y in pixels")
        command.add_argument("--id", type=int, help="the id of the anchor path (path-<id> in the SVG)")
        command.add_argument("--nested", action="store_true", help="take in the objects nested in it (a face's eyes)")
        command.add_argument("--same-fill", action="store_true",
                             help="take in the objects of every structure path of its colour (both ears, all spots)")
        if name == "recolor":
            command.add_argument("--hue", type=float, required=True, help="degrees to rotate the hue by (OKLCh)")
            command.add_argument("--saturation", type=float, default=1.0, help="chroma factor (1 = unchanged)")
            command.add_argument("--lightness", type=float, default=0.0, help="added to OKLab lightness, [-1, 1]")
            command.add_argument("-o", "--out", type=Path, required=True)
    lod = commands.add_parser("lod")
    lod.add_argument("svg", type=Path)
    group = lod.add_mutually_exclusive_group(required=True)
    group.add_argument("--layers", type=int, help="keep the first K layers")
    group.add_argument("--paths", type=int, help="keep the first M paths, back to front")
    lod.add_argument("-o", "--out", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        scene, background, rule = _load(args.svg)
        if args.command == "select":
            chosen = _object(scene, args, rule, background)
            print(" ".join(str(scene.paths[k].id) for k in chosen) if chosen else "background")
        elif args.command == "recolor":
            from vector.edit import recolour, shift_colour

            if not all(map(math.isfinite, (args.hue, args.saturation, args.lightness))):
                raise EditError("--hue, --saturation and --lightness must be finite numbers")
            if args.saturation < 0 or not -1 <= args.lightness <= 1:
                raise EditError("--saturation must be >= 0 and --lightness in [-1, 1]")
            chosen = _object(scene, args, rule, background)
            if chosen:
                recolour(scene, chosen, args.hue, args.saturation, args.lightness)
            else:
                background = tuple(shift_colour(background, args.hue, args.saturation, args.lightness))
            _write(scene, background, rule, args.out)
        else:
            from vector.edit import first_layers, first_paths

            count = args.layers if args.layers is not None else args.paths
            if count < 1:
                raise EditError("--layers and --paths take a count of at least 1")
            cut = first_layers(scene, count) if args.layers is not None else first_paths(scene, count)
            _write(cut, background, rule, args.out)
    except EditError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

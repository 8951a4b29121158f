"""``layervec-cache``: how large the stage cache is, and pruning it.

    layervec-cache                          # entries and size of the cache
    layervec-cache --max-size 5G            # drop the least recently used entries down to 5 GB
    layervec-cache --unused-days 30         # drop what no run has read for 30 days
    layervec-cache --max-size 500M --dry-run --root DIR

Every edit of a stage's code gives it new keys, so the entries of old code are never read
again: a researcher's sweeps leave gigabytes behind. Pruning removes whole entries (a run
that wants one back computes it again); a bad option ends with one line and status 2.
"""
from __future__ import annotations

import argparse
import re
import sys

UNITS = {"": 1, "K": 1e3, "M": 1e6, "G": 1e9, "T": 1e12}


def parse_size(text: str) -> int:
    """Bytes from ``500M``, ``2.5G``, ``1e9`` or ``123`` (decimal units, B optional)."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d*)?(?:[eE]\d+)?)\s*([KMGT]?)B?\s*", text, re.IGNORECASE)
    if not match:
        raise argparse.ArgumentTypeError(f"size must be bytes or a number with K, M, G or T, got {text!r}")
    return int(float(match.group(1)) * UNITS[match.group(2).upper()])


def parse_days(text: str) -> float:
    """Days from a number >= 0 (NaN and words refused)."""
    try:
        days = float(text)
    except ValueError:
        days = float("nan")
    if not days >= 0:  # also false for NaN
        raise argparse.ArgumentTypeError(f"days must be a number >= 0, got {text!r}")
    return days


def human(size: float) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if size < 1000:
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1000
    return f"{size:.1f} TB"


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"error: {message} (see layervec-cache -h)\n")


def main(argv=None) -> int:
    from layervec.app import default_cache_root
    from pipeline.cache import Cache

    parser = _Parser(prog="layervec-cache", description="Size of the stage cache; prune it.")
    parser.add_argument("--root", help="the cache folder (default: cache_dir's default, LAYERVEC_CACHE_DIR)")
    parser.add_argument("--max-size", type=parse_size, help="keep the most recently used entries up to this size")
    parser.add_argument("--unused-days", type=parse_days, help="remove the entries no run has read for this many days")
    parser.add_argument("--dry-run", action="store_true", help="say what would go, remove nothing")
    args = parser.parse_args(argv)
    root = default_cache_root(args.root)
    if args.root is None and not root.exists():
        print(f"{root}: no cache yet")  # nothing has run with the default cache
        return 0
    if not (root / "objects").is_dir():
        print(f"error: {root} is not a layervec cache (no objects/ folder)", file=sys.stderr)
        return 2
    cache = Cache(root)
    if args.max_size is None and args.unused_days is None:
        entries = cache.entries()
        print(f"{root}: {len(entries)} entries, {human(sum(size for _, size, _ in entries))}")
        return 0
    counts = cache.prune(args.max_size, None if args.unused_days is None else args.unused_days * 86400.0,
                         dry_run=args.dry_run)
    verb = "would remove" if args.dry_run else "removed"
    print(f"{root}: {verb} {counts['removed']} entries ({human(counts['freed'])}); "
          f"{counts['kept']} kept ({human(counts['kept_bytes'])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

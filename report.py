"""Aggregate the runs of a multirun folder: ``python report.py MULTIRUN_DIR [--out DIR]``.

Writes into ``DIR`` (default ``MULTIRUN_DIR/report``):

- ``results.csv``: one row per run (image, method, simplifier, segmenter, num_paths, mse,
  psnr, ssim, vec, paths, layers, seconds, and the run folder);
- ``mse_by_paths.svg``: MSE against the path count, one line per method (the paper's plot);
- ``vec.svg`` and ``vec.csv``: VeC mean and standard deviation per method (its table);
- ``summary.md``: the tables as markdown (mean over images per method and path count, and
  per swept setting for ablations; with true objects, a second table of the selection and
  level-of-detail figures);
- ``index.html``: per image, the input, every run's render (a link to the run's
  ``layers.html``, where a click recolours an object), a strip (input, structure alone,
  first 25 % of the paths, final) and its accumulated layers.
"""
from __future__ import annotations

import argparse
import csv
import html
import json
import math
import os
import sys
from collections import defaultdict
from pathlib import Path

# Figures against true objects (evaluation/segmenter=svg) and of the first paths alone.
OBJECT_FIGURES = ["edit_iou", "select_iou", "select_precision", "lod_mse_25", "lod_mse_50", "structure_mse",
                  "background_repaints"]
COLUMNS = ["image", "method", "simplifier", "segmenter", "num_paths", "mse", "svg_mse", "psnr", "ssim", "vec", "paths",
           "specks", "layers", "seconds", *OBJECT_FIGURES, "setting", "run"]
COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]


class ReportError(Exception):
    pass


def _short_target(node) -> str:
    target = (node or {}).get("_target_", "") if isinstance(node, dict) else ""
    return target.rsplit(".", 1)[-1].replace("Simplifier", "").replace("Segmenter", "").lower() or "-"


def collect(folder: Path) -> list[dict]:
    """One row per finished run under ``folder`` (a run has metrics.json and config.yaml)."""
    import yaml

    rows = []
    for metrics_file in sorted(folder.rglob("metrics.json")):
        run = metrics_file.parent
        if not (run / "config.yaml").exists():
            continue
        metrics = json.loads(metrics_file.read_text())
        config = yaml.safe_load((run / "config.yaml").read_text())
        overrides = {}
        hydra_overrides = run / ".hydra" / "overrides.yaml"
        if hydra_overrides.exists():
            for item in yaml.safe_load(hydra_overrides.read_text()) or []:
                key, _, value = item.partition("=")
                key = key.lstrip("+~")  # an added key is a setting like any other
                if key not in ("input", "method", "num_paths", "dataset", "experiment") and not key.startswith("hydra"):
                    overrides[key] = value
        rows.append({
            "image": Path(str(config.get("input", "?"))).stem,
            "method": metrics.get("method", config.get("method", {}).get("name", "?")),
            "simplifier": _short_target(config.get("simplifier")) if metrics.get("method") == "layered" else "-",
            "segmenter": _short_target(config.get("segmenter")) if metrics.get("method") == "layered" else "-",
            "num_paths": config.get("num_paths"),
            "mse": metrics.get("mse"), "svg_mse": metrics.get("svg_mse"), "psnr": metrics.get("psnr"),
            "ssim": metrics.get("ssim"), "vec": metrics.get("vec"), "paths": metrics.get("num_paths"),
            "specks": metrics.get("specks"), "layers": metrics.get("num_layers"),
            "seconds": (metrics.get("seconds") or {}).get("total"),
            **{key: metrics.get(key) for key in OBJECT_FIGURES},
            "setting": overrides,
            "run": os.path.relpath(run, folder),
        })
    # A run's setting: the overrides that differ between the runs (what an ablation sweeps).
    keys = {key for row in rows for key in row["setting"]}
    varying = sorted(k for k in keys if len({row["setting"].get(k) for row in rows}) > 1)
    for row in rows:
        row["setting"] = " ".join(f"{k}={row['setting'].get(k, '-')}" for k in varying)
    return rows


def _mean_std(values: list[float]) -> tuple[float, float]:
    values = [v for v in values if v is not None]
    if not values:
        return float("nan"), float("nan")
    mean = sum(values) / len(values)
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))


def line_chart(series: dict[str, list[tuple[float, float]]], title: str, x_label: str, y_label: str) -> str:
    """A small standalone SVG line chart; ``series`` maps a name to (x, y) points."""
    width, height, left, right, top, bottom = 520, 340, 70, 140, 40, 50
    points = [p for line in series.values() for p in line if p[1] == p[1]]
    if not points:
        return f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="60"><text x="10" y="30">{html.escape(title)}: no data</text></svg>'
    xs = sorted({p[0] for p in points})
    y_min, y_max = min(p[1] for p in points), max(p[1] for p in points)
    if y_max == y_min:
        y_max = y_min + 1e-9
    sx = lambda x: left + (xs.index(x) / max(1, len(xs) - 1)) * (width - left - right)  # noqa: E731
    sy = lambda y: top + (1 - (y - y_min) / (y_max - y_min)) * (height - top - bottom)  # noqa: E731
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">',
           f'<text x="{width / 2}" y="20" text-anchor="middle" font-size="14">{html.escape(title)}</text>',
           f'<line x1="{left}" y1="{height - bottom}" x2="{width - right}" y2="{height - bottom}" stroke="black"/>',
           f'<line x1="{left}" y1="{top}" x2="{left}" y2="{height - bottom}" stroke="black"/>',
           f'<text x="{(left + width - right) / 2}" y="{height - 12}" text-anchor="middle">{html.escape(x_label)}</text>',
           f'<text x="16" y="{(top + height - bottom) / 2}" transform="rotate(-90 16 {(top + height - bottom) / 2})" text-anchor="middle">{html.escape(y_label)}</text>']
    for x in xs:
        out.append(f'<text x="{sx(x):.1f}" y="{height - bottom + 16}" text-anchor="middle">{x:g}</text>')
    for k in range(5):
        y = y_min + (y_max - y_min) * k / 4
        out.append(f'<text x="{left - 6}" y="{sy(y) + 4:.1f}" text-anchor="end">{y:.4g}</text>')
    for index, (name, line) in enumerate(sorted(series.items())):
        colour = COLOURS[index % len(COLOURS)]
        line = sorted(p for p in line if p[1] == p[1])
        if len(line) > 1:
            out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" points="'
                       + " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in line) + '"/>')
        for x, y in line:
            out.append(f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="3" fill="{colour}"/>')
        out.append(f'<text x="{width - right + 10}" y="{top + 16 * index + 10}" fill="{colour}">{html.escape(name)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def bar_chart(bars: dict[str, tuple[float, float]], title: str, y_label: str) -> str:
    """A standalone SVG bar chart of (mean, std) per name, with std whiskers."""
    width, height, left, top, bottom = 520, 320, 60, 40, 50
    finite = {k: v for k, v in bars.items() if v[0] == v[0]}
    y_max = max([m + (s if s == s else 0) for m, s in finite.values()] + [1e-9])
    slot = (width - left - 20) / max(1, len(bars))
    sy = lambda y: top + (1 - y / y_max) * (height - top - bottom)  # noqa: E731
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">',
           f'<text x="{width / 2}" y="20" text-anchor="middle" font-size="14">{html.escape(title)}</text>',
           f'<line x1="{left}" y1="{height - bottom}" x2="{width - 20}" y2="{height - bottom}" stroke="black"/>',
           f'<text x="14" y="{(top + height - bottom) / 2}" transform="rotate(-90 14 {(top + height - bottom) / 2})" text-anchor="middle">{html.escape(y_label)}</text>']
    for index, (name, (mean, std)) in enumerate(bars.items()):
        x = left + slot * index + slot * 0.2
        colour = COLOURS[index % len(COLOURS)]
        if mean == mean:
            out.append(f'<rect x="{x:.1f}" y="{sy(mean):.1f}" width="{slot * 0.6:.1f}" height="{sy(0) - sy(mean):.1f}" fill="{colour}"/>')
            if std == std:
                cx = x + slot * 0.3
                out.append(f'<line x1="{cx:.1f}" y1="{sy(mean + std):.1f}" x2="{cx:.1f}" y2="{sy(max(0, mean - std)):.1f}" stroke="black"/>')
            out.append(f'<text x="{x + slot * 0.3:.1f}" y="{sy(mean) - 6:.1f}" text-anchor="middle">{mean:.1f}</text>')
        out.append(f'<text x="{x + slot * 0.3:.1f}" y="{height - bottom + 16}" text-anchor="middle">{html.escape(name)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def _label(row: dict) -> str:
    return row["method"] + (f" [{row['setting']}]" if row["setting"] else "")


def summary_tables(rows: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for row in rows:
        groups[(_label(row), row["num_paths"])].append(row)
    lines = ["| method / setting | N | images | MSE | SVG MSE | PSNR | SSIM | VeC % (mean ± std) | paths | layers | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (label, paths), members in sorted(groups.items(), key=lambda item: (item[0][0], item[0][1] or 0)):
        mse = _mean_std([r["mse"] for r in members])[0]
        svg_mse = _mean_std([r.get("svg_mse") for r in members])[0]
        psnr = _mean_std([r["psnr"] for r in members])[0]
        ssim = _mean_std([r["ssim"] for r in members])[0]
        vec, vec_std = _mean_std([None if r["vec"] is None else 100 * r["vec"] for r in members])
        count = _mean_std([r["paths"] for r in members])[0]
        layers = _mean_std([r["layers"] for r in members])[0]
        seconds = _mean_std([r["seconds"] for r in members])[0]
        lines.append(f"| {label} | {paths} | {len(members)} | {mse:.5f} | {svg_mse:.5f} | {psnr:.2f} | {ssim:.3f} | {vec:.1f} ± {vec_std:.1f} "
                     f"| {count:.0f} | {layers:.1f} | {seconds:.1f} |")
    if any(r.get(key) is not None for r in rows for key in OBJECT_FIGURES):
        lines += ["", "| method / setting | N | images | " + " | ".join(OBJECT_FIGURES) + " |",
                  "|---|---|---|" + "---|" * len(OBJECT_FIGURES)]
        for (label, paths), members in sorted(groups.items(), key=lambda item: (item[0][0], item[0][1] or 0)):
            means = [_mean_std([r.get(key) for r in members])[0] for key in OBJECT_FIGURES]
            lines.append(f"| {label} | {paths} | {len(members)} | "
                         + " | ".join("-" if m != m else (f"{m:.3f}" if "iou" in k or "precision" in k
                                                          else f"{m:.1f}" if k == "background_repaints" else f"{m:.5f}")
                                      for k, m in zip(OBJECT_FIGURES, means)) + " |")
    return "\n".join(lines) + "\n"


def html_page(rows: list[dict], folder: Path, out: Path) -> str:
    by_image: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        by_image[row["image"]].append(row)
    link = lambda run, name: html.escape(os.path.relpath(folder / run / name, out))  # noqa: E731
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8"><title>layervec report</title>',
             "<style>body{font-family:sans-serif;margin:1em}figure{display:inline-block;margin:4px;text-align:center}"
             "img{width:160px;image-rendering:pixelated;border:1px solid #ccc}figcaption{font-size:12px}"
             ".layers img{width:90px}</style></head><body>",
             "<h1>layervec report</h1>", '<p><a href="results.csv">results.csv</a> · <a href="summary.md">summary.md</a></p>',
             '<img src="mse_by_paths.svg" alt="MSE by path count" style="width:auto;border:0">',
             '<img src="vec.svg" alt="VeC per method" style="width:auto;border:0">']
    for image, members in sorted(by_image.items()):
        members.sort(key=lambda r: (r["method"], r["num_paths"] or 0, r["setting"]))
        parts.append(f"<h2>{html.escape(image)}</h2><div>")
        parts.append(f'<figure><img src="{link(members[0]["run"], "input.png")}" alt="input"><figcaption>input</figcaption></figure>')
        for row in members:
            caption = f"{_label(row)} N={row['num_paths']}<br>MSE {row['mse']:.2e}"  # vector images reach 1e-5
            if row["vec"] is not None:
                caption += f" · VeC {100 * row['vec']:.0f}%"
            render = f'<img src="{link(row["run"], "final.png")}" alt="{html.escape(_label(row))}">'
            if (folder / row["run"] / "layers.html").exists():  # its page: the layers, and a click recolours an object
                render = f'<a href="{link(row["run"], "layers.html")}">{render}</a>'
            parts.append(f"<figure>{render}<figcaption>{caption}</figcaption></figure>")
        parts.append("</div>")
        for row in members:
            # The strip: what the SVG shows with its front hidden, up to the whole of it.
            strip = [("input.png", "input"), ("lod/structure.png", "structure alone"), ("lod/first_25.png", "first 25 %"),
                     ("final.png", "final")]
            shown = [(name, caption) for name, caption in strip if (folder / row["run"] / name).exists()]
            if len(shown) > 2:
                parts.append(f'<div class="layers"><b>{html.escape(_label(row))} N={row["num_paths"]}: levels of detail</b><br>')
                for name, caption in shown:
                    parts.append(f'<figure><img src="{link(row["run"], name)}" alt="{caption}"><figcaption>{caption}</figcaption></figure>')
                parts.append("</div>")
        for row in members:
            layers = sorted((folder / row["run"] / "layers").glob("upto_*.png"), key=lambda p: int(p.stem.split("_")[1]))
            if len(layers) > 1:
                parts.append(f'<div class="layers"><b>{html.escape(_label(row))} N={row["num_paths"]}: layers</b><br>')
                for layer in layers:
                    parts.append(f'<figure><img src="{link(row["run"], "layers/" + layer.name)}" alt="{layer.stem}">'
                                 f"<figcaption>{layer.stem.replace('upto_', '0..')}</figcaption></figure>")
                parts.append("</div>")
    parts.append("</body></html>")
    return "\n".join(parts)


def build(folder: Path, out: Path) -> list[dict]:
    """Write every report file for the runs under ``folder`` into ``out``; return the rows."""
    if not folder.is_dir():
        raise ReportError(f"{folder} is not a folder; pass a multirun folder such as multirun/compare_methods/<time>")
    rows = collect(folder)
    if not rows:
        raise ReportError(f"no finished run (metrics.json + config.yaml) under {folder}")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    series: dict[str, list] = defaultdict(list)
    grouped: dict[tuple, list] = defaultdict(list)
    for row in rows:
        grouped[(_label(row), row["num_paths"])].append(row["mse"])
    for (label, paths), values in grouped.items():
        series[label].append((paths, _mean_std(values)[0]))
    (out / "mse_by_paths.svg").write_text(line_chart(series, "MSE against path count", "paths", "MSE"))
    vec: dict[str, list] = defaultdict(list)
    for row in rows:
        if row["vec"] is not None:
            vec[_label(row)].append(100 * row["vec"])
    bars = {label: _mean_std(values) for label, values in sorted(vec.items())}
    (out / "vec.svg").write_text(bar_chart(bars, "VeC per method (mean, std)", "VeC %"))
    with open(out / "vec.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["method", "vec_mean", "vec_std", "runs"])
        for label, (mean, std) in bars.items():
            writer.writerow([label, round(mean, 2), round(std, 2), len(vec[label])])
    (out / "summary.md").write_text(summary_tables(rows))
    (out / "index.html").write_text(html_page(rows, folder, out))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description="Aggregate a multirun folder into tables, plots and an HTML page.")
    parser.add_argument("folder", type=Path)
    parser.add_argument("--out", type=Path, help="where to write (default FOLDER/report)")
    args = parser.parse_args()
    out = args.out or args.folder / "report"
    try:
        rows = build(args.folder, out)
    except ReportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(summary_tables(rows))
    print(out / "index.html")
    return 0


if __name__ == "__main__":
    sys.exit(main())

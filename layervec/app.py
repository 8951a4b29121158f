"""The command line: ``layervec [key=value ...]`` (or ``python run.py``), Hydra overrides.

Composes the config, runs the method's graph of cached stages and writes what the user
looks at into the run folder (``hydra.run.dir``); prints the path of the main result.
``input`` may be one image, a folder or a glob: a batch (``layervec.batch``). With
``objective=METRIC`` the run returns that figure (the mean over a batch), which Hydra's
sweepers (Optuna) minimise or maximise.
"""
from __future__ import annotations

import json
import logging
import os
import sys
import time
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
# In a checkout the configs and data sit beside the package (conf/, data/); an installed
# wheel carries them inside it (layervec/conf, layervec/data: pyproject.toml maps them).
CHECKOUT = PACKAGE.parent if (PACKAGE.parent / "pyproject.toml").is_file() and (PACKAGE.parent / "conf").is_dir() else None
CONFIG_PATH = str(CHECKOUT / "conf") if CHECKOUT else "pkg://layervec.conf"
ROOT = CHECKOUT or PACKAGE  # where data/ is: the development set in a checkout, the sample when installed
SAMPLE = ROOT / "data" / "astronaut.png"
MAX_PATHS = 4096
# Above this canvas a CPU run takes far too long (4096 px spent six minutes simplifying and
# was still segmenting after ten); larger canvases are for device=cuda.
MAX_CPU_CANVAS = 1024

log = logging.getLogger("layervec")


RASTER_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp", ".bmp", ".gif", ".tif", ".tiff")


def image_suffixes() -> tuple[str, ...]:
    """The suffixes of the files a batch takes: rasters, and the SVGs the load stage reads."""
    from stages.objects import SVG_SUFFIXES

    return RASTER_SUFFIXES + SVG_SUFFIXES


def inputs(paths) -> list[Path]:
    """The inputs among ``paths``, sorted: the files with an image suffix, less each SVG
    whose raster of the same name is among them too (it is that raster's source, its true
    objects, not a second input)."""
    suffixes = image_suffixes()
    files = {Path(p) for p in paths if Path(p).is_file() and Path(p).suffix.lower() in suffixes}
    rasters = {p.with_suffix("") for p in files if p.suffix.lower() in RASTER_SUFFIXES}
    return sorted(p for p in files if p.suffix.lower() in RASTER_SUFFIXES or p.with_suffix("") not in rasters)


def image_files(folder: Path) -> list[Path]:
    """The inputs (``inputs``) of ``folder``, sorted (none when it is not a folder)."""
    return inputs(folder.iterdir()) if folder.is_dir() else []


def _images_in(folder, with_source: bool = False) -> str:
    """The image files of ``folder`` (only those with an SVG source of the same name beside
    them when ``with_source``), comma-separated, as a sweep over ``input``."""
    path = Path(str(folder)).expanduser()
    if not path.is_absolute() and not path.is_dir():
        path = ROOT / path  # the bundled data/ from anywhere
    files = image_files(path)
    if with_source:
        files = [p for p in files if p.with_suffix(".svg").is_file()]
    if not files:
        # A sweep over nothing would silently run nothing.
        return str(path / "(no images here)")
    return ",".join(str(p.absolute()) for p in files)


def _live_steps(total, num_paths, schedule) -> int:
    """The step budget shared equally by the blocks LIVE needs to reach ``num_paths``."""
    from stages.visual import schedule_blocks

    return max(1, int(total) // max(1, len(schedule_blocks(list(schedule), 0, int(num_paths)))))


def register_resolvers() -> None:
    """Config helpers: ``${images:DIR}``, ``${vector_images:DIR}`` (those with an SVG source), ``${live_steps:...}``, ``${share:T,a,b}`` (T*a//b)."""
    from omegaconf import OmegaConf

    for name, function in {
        "images": _images_in,
        "vector_images": lambda folder: _images_in(folder, with_source=True),
        "live_steps": _live_steps,
        "share": lambda total, a, b: int(total) * int(a) // int(b),
        "rest_of_share": lambda total, a, b: int(total) - int(total) * int(a) // int(b),
    }.items():
        OmegaConf.register_new_resolver(name, function, replace=True)


def check_device(device) -> None:
    """Refuse a device this machine does not have, in one line."""
    from pipeline import UserError

    text = str(device)
    if text == "cpu":
        return
    if not (text == "cuda" or text.startswith("cuda:") and text[5:].isdigit()):
        raise UserError(f"device must be cpu, cuda or cuda:N, got {text!r}")
    import torch

    if not torch.cuda.is_available():
        raise UserError(f"device={text} asked for, but this machine has no CUDA device that torch can use; pass device=cpu")
    if ":" in text and int(text[5:]) >= torch.cuda.device_count():
        raise UserError(f"device={text} asked for, but torch sees {torch.cuda.device_count()} CUDA device(s)")


def check_settings(cfg) -> None:
    """Reject top-level settings that make no sense, with a one-line reason."""
    from pipeline import UserError, check_seed

    check_device(cfg.device)
    size = cfg.canvas.get("size")
    if str(cfg.device) == "cpu" and isinstance(size, int) and size > MAX_CPU_CANVAS:
        raise UserError(f"canvas.size={size} is more than a CPU run finishes in reasonable time; pass canvas.size="
                        f"{MAX_CPU_CANVAS} or less (512 is the paper's), or device=cuda")
    num_paths = cfg.get("num_paths")
    if not isinstance(num_paths, int) or isinstance(num_paths, bool) or not 1 <= num_paths <= MAX_PATHS:
        raise UserError(f"num_paths must be an integer from 1 to {MAX_PATHS}, got {num_paths!r}")
    check_seed(cfg.seed)


def cache_root(cfg) -> Path:
    """``cache_dir``; unset: the checkout's cache/, or the user's cache folder for an installed copy."""
    return default_cache_root(cfg.cache_dir)


def default_cache_root(cache_dir: str | None = None) -> Path:
    """``cache_dir`` (``LAYERVEC_CACHE_DIR`` when None); unset too: the checkout's cache/, or
    the user's cache folder for an installed copy."""
    cache_dir = cache_dir or os.environ.get("LAYERVEC_CACHE_DIR")
    if cache_dir:
        return Path(cache_dir).expanduser().absolute()
    if CHECKOUT:
        return CHECKOUT / "cache"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache").expanduser() / "layervec"


def execute(cfg, run_dir: Path) -> dict:
    """Run the method declared in ``cfg.method`` and fill ``run_dir``; return the metrics."""
    from omegaconf import OmegaConf

    from pipeline.cache import Cache
    from pipeline.graph import Graph

    start = time.perf_counter()
    from pipeline import UserError
    from pipeline.threads import apply_thread_policy

    if cfg.input is None:
        cfg.input = str(SAMPLE)
    check_settings(cfg)
    try:
        apply_thread_policy(cfg.get("threads", "auto"))
    except ValueError as error:
        raise UserError(str(error)) from None
    run_dir.mkdir(parents=True, exist_ok=True)
    cache = Cache(cache_root(cfg), lock_mode=cfg.cache.lock, stale_seconds=cfg.cache.stale_seconds)
    graph = Graph.from_config(cfg.method.stages, cfg, cache)
    lineage = graph.run()
    metrics = graph.report(run_dir)
    metrics["seconds"] = {name: round(record.compute_seconds, 4) for name, record in lineage.items()}
    metrics["seconds"]["total"] = round(sum(r.compute_seconds for r in lineage.values()), 4)
    metrics["seconds"]["this_run"] = round(time.perf_counter() - start, 4)
    metrics["method"] = cfg.method.name
    (run_dir / "lineage.json").write_text(json.dumps(graph.lineage_json(), indent=1))
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    return metrics


def _main():
    import hydra
    from hydra.core.hydra_config import HydraConfig

    register_resolvers()

    @hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
    def main(cfg) -> float | None:
        from layervec.batch import batch_inputs, execute_batch, objective_of

        run_dir = Path(HydraConfig.get().runtime.output_dir)
        try:
            files = batch_inputs(cfg.input)
            if files is None:
                metrics = execute(cfg, run_dir)
                value = objective_of(cfg, [metrics])
                result = run_dir / "final.svg"
                print(result if result.exists() else run_dir)
            else:
                value = execute_batch(cfg, files, run_dir)
        except _USER_ERRORS as error:
            # Hydra reports exceptions raised inside a job at length; SystemExit it leaves alone.
            _fail(error)
        return value

    main()


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def _user_errors() -> tuple[type[BaseException], ...]:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from pipeline import UserError

    return UserError, HydraException, OmegaConfBaseException


def _fail(error: BaseException) -> None:
    from pipeline import UserError

    hint = "" if isinstance(error, UserError) else " (see layervec --help)"
    print(f"error: {_one_line(error)}{hint}", file=sys.stderr)
    raise SystemExit(2)


_USER_ERRORS = _user_errors()


def cli() -> int:
    # Errors raised while Hydra composes the config reach us instead of Hydra's multi-line
    # report, so that a bad option is one line on stderr and exit status 2.
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        _main()
    except _USER_ERRORS as error:
        _fail(error)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(cli())

"""Batch runs: ``input`` naming a folder or a glob vectorizes every image in it.

One progress bar, one run folder per image under the run folder (named by the image's
stem, with its own ``layervec.log``), a ``summary.csv`` of every image's figures, one
shared cache. ``jobs`` images are vectorized side by side, each in a process of its own
with one torch thread (``jobs: auto``: one per core). An image that cannot be read is
reported in one line and skipped; the batch fails (exit status 2) at the end, after the
others are done.
"""
from __future__ import annotations

import csv
import glob
import logging
import shutil
import sys
from pathlib import Path

from pipeline import UserError

GLOB_CHARACTERS = "*?["


def batch_inputs(value) -> list[Path] | None:
    """The image files that ``input`` names when it is a folder or a glob, sorted; None
    when it names one file (or nothing: the bundled sample). Raises ``UserError`` when a
    folder or glob holds no image."""
    from layervec.app import image_files, image_suffixes, inputs

    if value is None:
        return None
    text = str(value)
    path = Path(text).expanduser()
    if path.is_dir():
        files = image_files(path)
    elif any(c in text for c in GLOB_CHARACTERS) and not path.exists():
        files = inputs(glob.glob(str(path), recursive=True))
    else:
        return None
    if not files:
        kind = "a directory" if path.is_dir() else "a pattern"
        raise UserError(f"input {text!r} is {kind} that holds no image ({', '.join(image_suffixes())})")
    return sorted(p.absolute() for p in files)


def run_names(files: list[Path]) -> list[str]:
    """A run folder name per file: its stem, with its suffix where two files share a stem."""
    stems = [p.stem for p in files]
    return [p.stem if stems.count(p.stem) == 1 else p.name.replace(".", "_") for p in files]


def figure(metrics: dict, name: str):
    """The figure ``name`` of a run's metrics (dots reach into nested ones: ``seconds.total``)."""
    value = metrics
    for part in name.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def objective_of(cfg, runs: list[dict]) -> float | None:
    """The mean of the figure named by ``cfg.objective`` over ``runs`` (None without one)."""
    name = cfg.get("objective")
    if name is None:
        return None
    values = [figure(metrics, str(name)) for metrics in runs]
    if not runs or any(not isinstance(v, (int, float)) or isinstance(v, bool) for v in values):
        known = sorted(k for k, v in (runs[0] if runs else {}).items() if isinstance(v, (int, float)))
        raise UserError(f"objective={name} is not a number this run reports; choose one of {', '.join(known)}")
    return float(sum(values) / len(values))


def _scalars(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}


def batch_jobs(setting, cores: int, images: int) -> int:
    """How many images run side by side: ``setting`` (auto = one per core, or an int >= 1),
    never more than there are ``images``. Raises ``UserError`` for anything else."""
    from pipeline.threads import count_setting

    try:
        jobs = count_setting("jobs", setting, cores)
    except ValueError as error:
        raise UserError(str(error)) from None
    return min(jobs, max(1, images))


def vectorize_one(config: dict, run_dir: str) -> tuple[str, dict | str]:
    """Vectorize one image of a batch by its resolved ``config`` into ``run_dir`` (its
    ``layervec.log`` included); return ("done", metrics) or ("failed", one-line reason).
    Runs in a worker process as well as in this one."""
    from omegaconf import OmegaConf

    from layervec.app import _USER_ERRORS, _one_line, execute

    folder = Path(run_dir)
    folder.mkdir(parents=True, exist_ok=True)
    log = logging.FileHandler(folder / "layervec.log", encoding="utf-8")
    log.setFormatter(logging.Formatter("[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"))
    root = logging.getLogger()
    root.addHandler(log)
    level = root.level
    root.setLevel(min(level, logging.INFO) if level else logging.INFO)
    try:
        return "done", execute(OmegaConf.create(config), folder)
    except _USER_ERRORS as error:
        return "failed", _one_line(error)
    finally:
        root.removeHandler(log)
        root.setLevel(level)
        log.close()


def execute_batch(cfg, files: list[Path], run_dir: Path) -> float | None:
    """Vectorize ``files`` into ``run_dir/<name>/``; write ``run_dir/summary.csv``; return the
    objective's mean over the images done. Raises ``UserError`` at the end if any failed."""
    from joblib import Parallel, delayed
    from omegaconf import OmegaConf
    from tqdm import tqdm

    from pipeline.threads import available_cores

    jobs = batch_jobs(cfg.get("jobs", 1), available_cores(), len(files))
    run_dir.mkdir(parents=True, exist_ok=True)
    rows, done, failed = [], [], []
    console = [h for h in logging.getLogger().handlers if isinstance(h, logging.StreamHandler)
               and getattr(h, "stream", None) in (sys.stderr, sys.stdout)]
    levels = [h.level for h in console]
    for handler in console:  # the bar says how far it is; the per-stage lines stay in the log file
        handler.setLevel(max(handler.level, logging.WARNING))
    names = run_names(files)
    # Each image's config is resolved here: the workers need neither Hydra nor the resolvers.
    configs = [OmegaConf.to_container(OmegaConf.merge(cfg, {"input": str(file)}), resolve=True) for file in files]
    try:
        with tqdm(total=len(files), desc="vectorizing", unit="image", file=sys.stderr) as bar:
            results = Parallel(n_jobs=jobs, return_as="generator")(
                delayed(vectorize_one)(config, str(run_dir / name)) for config, name in zip(configs, names))
            for file, name, (status, outcome) in zip(files, names, results):
                if status == "failed":
                    failed.append(file)
                    shutil.rmtree(run_dir / name, ignore_errors=True)  # only what this failed run began
                    tqdm.write(f"error: {file.name}: {outcome}", file=sys.stderr)
                    rows.append({"image": str(file), "run": name, "status": "failed", "error": outcome})
                else:
                    done.append(outcome)
                    rows.append({"image": str(file), "run": name, "status": "done", "error": "", **_scalars(outcome),
                                 "seconds": outcome.get("seconds", {}).get("this_run")})
                bar.update(1)
    finally:
        for handler, level in zip(console, levels):
            handler.setLevel(level)
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(run_dir / "summary.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    print(run_dir / "summary.csv")
    if failed:
        raise UserError(f"{len(failed)} of {len(files)} images failed ({', '.join(p.name for p in failed)}); "
                        f"the others are in {run_dir}")
    return objective_of(cfg, done)

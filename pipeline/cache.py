"""Content-addressed store of stage outputs.

Layout under the root::

    objects/<k[:2]>/<key>/   one published entry: artifact files + manifest.json
    locks/<key>.lock         per-key lock files
    tmp/                     entries being written (moved into objects/ atomically)

An entry is published by writing it into ``tmp/`` and renaming it into place, so a
reader never sees a half-written entry. Every read checks the manifest's checksums; an
entry that fails is treated as missing and removed, never trusted. A read that finds an
entry intact marks it used (its manifest's modification time), which ``prune`` goes by.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import shutil
import socket
import time
import uuid
from pathlib import Path
from typing import Any, Iterator

from pipeline.artifacts import read_artifact, write_artifact
from pipeline.hashing import hash_file

log = logging.getLogger(__name__)
MANIFEST = "manifest.json"
LOCK_MODES = ("flock", "lockfile")


class Cache:
    """A cache rooted at ``root``.

    ``lock_mode`` is ``flock`` (fcntl locks; right on a local disk) or ``lockfile`` (an
    ``O_EXCL`` lock file, for shared filesystems where flock is unreliable); a lock file
    older than ``stale_seconds`` is taken to belong to a dead process and broken.
    """

    def __init__(self, root: str | os.PathLike, lock_mode: str = "flock", stale_seconds: float = 3600.0):
        if lock_mode not in LOCK_MODES:
            raise ValueError(f"cache lock mode must be one of {LOCK_MODES}, not {lock_mode!r}")
        self.root = Path(root).absolute()
        self.lock_mode = lock_mode
        self.stale_seconds = stale_seconds
        for sub in ("objects", "locks", "tmp"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    def entry_dir(self, key: str) -> Path:
        return self.root / "objects" / key[:2] / key

    # -- reading ---------------------------------------------------------------
    def manifest(self, key: str) -> dict[str, Any] | None:
        """The manifest of a complete, intact entry, or None (missing or damaged)."""
        folder = self.entry_dir(key)
        try:
            manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
            if manifest.get("key") != key:
                raise ValueError("manifest names another key")
            for name, expected in manifest["files"].items():
                path = folder / name
                if path.stat().st_size != expected["bytes"] or hash_file(path) != expected["sha256"]:
                    raise ValueError(f"checksum mismatch in {name}")
        except FileNotFoundError:
            if folder.exists():
                log.warning("cache entry %s is incomplete; it will be recomputed", key[:12])
            return None
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
            log.warning("cache entry %s is damaged (%s); it will be recomputed", key[:12], error)
            return None
        with contextlib.suppress(OSError):  # a read-only cache is still readable
            os.utime(folder / MANIFEST)
        return manifest

    def load(self, key: str) -> dict[str, Any] | None:
        """The artifact stored under ``key``, or None when missing or damaged."""
        manifest = self.manifest(key)
        if manifest is None:
            return None
        try:
            return read_artifact(self.entry_dir(key), list(manifest["files"]))
        except (OSError, ValueError) as error:
            log.warning("cache entry %s cannot be read (%s); it will be recomputed", key[:12], error)
            return None

    # -- writing ---------------------------------------------------------------
    def publish(self, key: str, artifact: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
        """Store ``artifact`` under ``key`` atomically; call it while holding ``lock(key)``.

        ``info`` (parameters, inputs, versions, timing) goes into the manifest.
        Returns the manifest.
        """
        tmp = self.root / "tmp" / f"{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
        tmp.mkdir(parents=True)
        try:
            names = write_artifact(artifact, tmp)
            files = {name: {"bytes": (tmp / name).stat().st_size, "sha256": hash_file(tmp / name)} for name in names}
            manifest = dict(info, key=key, files=files, created=time.time())
            (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True, allow_nan=False), encoding="utf-8")
            final = self.entry_dir(key)
            final.parent.mkdir(parents=True, exist_ok=True)
            if final.exists():
                self._discard(final)
            os.replace(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return manifest

    def discard(self, key: str) -> None:
        """Remove a damaged entry; call it while holding ``lock(key)``."""
        folder = self.entry_dir(key)
        if folder.exists():
            self._discard(folder)

    def _discard(self, folder: Path) -> None:
        # Rename first so that no reader ever sees a half-deleted entry.
        trash = self.root / "tmp" / f"discard.{folder.name}.{uuid.uuid4().hex[:8]}"
        os.replace(folder, trash)
        shutil.rmtree(trash, ignore_errors=True)

    # -- pruning ---------------------------------------------------------------
    def entries(self) -> list[tuple[str, int, float]]:
        """Every published entry as (key, bytes, last used as a Unix time), least recently
        used first."""
        found = []
        for folder in (self.root / "objects").glob("*/*"):
            with contextlib.suppress(OSError):  # gone while we looked: not an entry any more
                size = sum(path.stat().st_size for path in folder.iterdir())
                found.append((folder.name, size, (folder / MANIFEST).stat().st_mtime))
        return sorted(found, key=lambda entry: (entry[2], entry[0]))

    def prune(self, max_bytes: int | None = None, unused_for: float | None = None,
              dry_run: bool = False) -> dict[str, int]:
        """Remove the entries not used for ``unused_for`` seconds, then the least recently
        used until the rest takes at most ``max_bytes``; also what crashed writers left in
        ``tmp/``. Each entry goes whole, under its lock, so a run never reads half of one
        (a run that wanted it computes it again). ``dry_run``: remove nothing, count what
        would go. Returns the counts: ``removed``, ``freed`` (bytes), ``kept``, ``kept_bytes``.
        """
        entries = self.entries()
        total = sum(size for _, size, _ in entries)
        cutoff = time.time() - unused_for if unused_for is not None else None
        removed = freed = 0
        for key, size, used in entries:
            if not ((cutoff is not None and used < cutoff) or (max_bytes is not None and total - freed > max_bytes)):
                break  # least recently used first: every later entry is kept too
            if not dry_run:
                with self.lock(key):
                    self.discard(key)
            removed, freed = removed + 1, freed + size
        if not dry_run:
            for leftover in (self.root / "tmp").iterdir():
                with contextlib.suppress(OSError):
                    if time.time() - leftover.stat().st_mtime <= self.stale_seconds:
                        continue  # a writer may still be at work on it
                    if leftover.is_dir():
                        shutil.rmtree(leftover)
                    else:
                        leftover.unlink()
        return {"removed": removed, "freed": freed, "kept": len(entries) - removed, "kept_bytes": total - freed}

    # -- locking ---------------------------------------------------------------
    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        path = self.root / "locks" / f"{key}.lock"
        if self.lock_mode == "flock":
            with open(path, "a+") as handle:
                fcntl.flock(handle, fcntl.LOCK_EX)
                try:
                    yield
                finally:
                    fcntl.flock(handle, fcntl.LOCK_UN)
        else:
            self._acquire_lockfile(path)
            try:
                yield
            finally:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()

    def _acquire_lockfile(self, path: Path) -> None:
        delay = 0.01
        while True:
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                with contextlib.suppress(FileNotFoundError):
                    if time.time() - path.stat().st_mtime > self.stale_seconds:
                        log.warning("breaking stale cache lock %s", path.name)
                        path.unlink()
                        continue
                time.sleep(delay)
                delay = min(delay * 2, 0.5)
                continue
            except OSError as error:  # pragma: no cover - depends on the filesystem
                if error.errno != errno.EEXIST:
                    raise
                continue
            with os.fdopen(fd, "w") as handle:
                handle.write(f"{socket.gethostname()} {os.getpid()}\n")
            return

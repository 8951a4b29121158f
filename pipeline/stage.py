"""What a stage is.

A stage is a class with a ``VERSION`` (bump it when the output for the same inputs
changes) whose constructor takes its parameters and whose ``run`` takes upstream
artifacts by name and returns a new artifact (a ``dict`` of arrays and JSON values,
see ``pipeline.artifacts``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

Artifact = dict[str, Any]


class Stage:
    VERSION: int = 1
    # Parameters that only say where data comes from (a file path); the content they
    # point at enters the key through ``fingerprint`` instead, so a renamed copy hits.
    UNKEYED: tuple[str, ...] = ()

    def __init__(self, **params: Any) -> None:
        self.params = params

    def fingerprint(self) -> str | None:
        """Content hash of data the stage reads from outside the graph (a file), or None.

        It enters the cache key, so a source stage is recomputed when its data changes.
        """
        return None

    def run(self, **inputs: Artifact) -> Artifact:
        raise NotImplementedError

    def report(self, artifact: Artifact, run_dir: Path) -> dict[str, Any]:
        """Write user-facing files of this stage into ``run_dir``; return metrics."""
        return {}

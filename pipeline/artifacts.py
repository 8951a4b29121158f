"""Writing and reading artifacts without pickle.

An artifact is a flat ``dict`` from names to values. NumPy arrays go to ``arrays.npz``
(``allow_pickle=False``: numeric, bool and fixed-width string arrays only); ``str`` values
whose name ends in a file suffix (``.svg``, ``.html``, ``.txt``) become files of their own;
everything else must be JSON and goes to ``values.json``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

TEXT_SUFFIXES = (".svg", ".html", ".txt", ".csv")
ARRAYS_FILE = "arrays.npz"
VALUES_FILE = "values.json"


def _is_text_file(name: str, value: Any) -> bool:
    return isinstance(value, str) and name.endswith(TEXT_SUFFIXES)


def write_artifact(artifact: dict[str, Any], folder: Path) -> list[str]:
    """Write ``artifact`` into ``folder``; return the names of the files written."""
    arrays: dict[str, np.ndarray] = {}
    values: dict[str, Any] = {}
    written = []
    for name, value in artifact.items():
        if isinstance(value, np.ndarray):
            if value.dtype == object:
                raise TypeError(f"artifact entry {name!r} is an object array, which cannot be stored without pickle")
            arrays[name] = value
        elif _is_text_file(name, value):
            if "/" in name or name.startswith("."):
                raise ValueError(f"artifact file name {name!r} must be a plain file name")
            (folder / name).write_text(value, encoding="utf-8")
            written.append(name)
        else:
            values[name] = value
    if arrays:
        np.savez(folder / ARRAYS_FILE, **arrays)
        written.append(ARRAYS_FILE)
    (folder / VALUES_FILE).write_text(json.dumps(values, sort_keys=True, allow_nan=False), encoding="utf-8")
    written.append(VALUES_FILE)
    return written


def read_artifact(folder: Path, files: list[str]) -> dict[str, Any]:
    artifact: dict[str, Any] = {}
    for name in files:
        path = folder / name
        if name == ARRAYS_FILE:
            with np.load(path, allow_pickle=False) as data:
                artifact.update({key: data[key] for key in data.files})
        elif name == VALUES_FILE:
            artifact.update(json.loads(path.read_text(encoding="utf-8")))
        else:
            artifact[name] = path.read_text(encoding="utf-8")
    return artifact

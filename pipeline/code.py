"""A digest of the code behind a stage, for its cache key.

A stage's key holds the source of its module and of every module of its own project that
the module imports, directly or through others (imports inside functions count), so that
changed code never meets results stored by the old code. ``VERSION`` stays for bumps that
no source change shows (a changed model file, a changed meaning).

The project's modules are those whose top-level package belongs to the same installed
distribution as the stage's module, or, for code that is not installed (a checkout on the
path), those that sit in the same folder as the stage's top-level package.
"""
from __future__ import annotations

import ast
import functools
import hashlib
import importlib.metadata
import importlib.util
import sys
from pathlib import Path


@functools.lru_cache(maxsize=None)
def _top_level_file(top: str) -> Path | None:
    """The source file of top-level module ``top``: a module's .py, a package's __init__.py,
    or, for a namespace package (a folder of modules without __init__.py), the folder."""
    module = sys.modules.get(top)
    origin = getattr(module, "__file__", None) if module is not None else None
    locations = list(getattr(module, "__path__", None) or []) if module is not None else []
    if origin is None and not locations:
        try:
            spec = importlib.util.find_spec(top)  # a top-level name: nothing is imported
        except (ImportError, ValueError):
            return None
        origin = spec.origin if spec is not None else None
        locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if origin and origin.endswith(".py"):
        return Path(origin)
    return Path(locations[0]) if origin is None and locations else None


def _source_file(name: str) -> Path | None:
    """The source file of module ``name``, found by its path alone: importing a submodule
    to ask would import its parents (and torch with them). None for a namespace package
    itself, which has no source."""
    parts = name.split(".")
    top = _top_level_file(parts[0])
    if top is None or len(parts) == 1:
        return top if top is not None and top.is_file() else None
    if top.is_dir():
        folder = top.joinpath(*parts[1:])
    elif top.name != "__init__.py":
        return None  # a plain module has no submodules
    else:
        folder = top.parent.joinpath(*parts[1:])
    for candidate in (folder.with_suffix(".py"), folder / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=None)
def project_packages(top: str) -> frozenset[str]:
    """The top-level names that make one project with the top-level package ``top``."""
    names = {top}
    source = _top_level_file(top)
    if source is None:
        return frozenset(names)
    if {"site-packages", "dist-packages"} & set(source.parts):
        owners = importlib.metadata.packages_distributions()
        distributions = set(owners.get(top, ()))
        names |= {name for name, dists in owners.items() if distributions & set(dists)}
    else:
        folder = source.parent if source.is_dir() or source.name != "__init__.py" else source.parent.parent
        names |= {p.name for p in folder.iterdir() if p.is_dir() and any(p.glob("*.py"))}  # packages, namespace ones too
        names |= {p.stem for p in folder.glob("*.py")}
    return frozenset(names)


def _imports(tree: ast.AST, name: str, is_package: bool) -> set[str]:
    """Every module that the code of module ``name`` imports (and submodules it names)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = name.split(".")
                base = parts if is_package else parts[:-1]
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found |= {f"{module}.{alias.name}" for alias in node.names if alias.name != "*"}
    return {m for m in found if m}


@functools.lru_cache(maxsize=None)
def code_digest(module_name: str) -> str:
    """SHA-256 over the sources of ``module_name`` and the project modules it reaches."""
    sources = code_sources(module_name)
    digest = hashlib.sha256()
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + hashlib.sha256(sources[name]).digest())
    return digest.hexdigest()


@functools.lru_cache(maxsize=None)
def _module_source(name: str) -> tuple[bytes, frozenset[str]] | None:
    """The source bytes of module ``name`` and the modules it imports; None without a source.
    Kept for the process: every stage reaches the same shared modules, and parsing them once
    per stage cost more than half a second per run."""
    path = _source_file(name)
    if path is None:
        return None
    data = path.read_bytes()
    try:
        tree = ast.parse(data)
    except SyntaxError:
        return data, frozenset()
    return data, frozenset(_imports(tree, name, path.name == "__init__.py"))


def code_sources(module_name: str) -> dict[str, bytes]:
    """The source bytes of ``module_name`` and of every project module it reaches, by name."""
    packages = project_packages(module_name.split(".")[0])
    sources: dict[str, bytes] = {}
    queue = [module_name]
    while queue:
        name = queue.pop()
        if name in sources:
            continue
        found = _module_source(name)
        if found is None:
            continue
        sources[name], imports = found
        queue.extend(m for m in imports if m.split(".")[0] in packages and m not in sources)
    return sources

"""Build a DAG of stages from config, run it through the cache, record lineage.

A graph is declared as an ordered mapping of nodes::

    stages:
      load:     {config: load}
      simplify: {config: simplifier, inputs: {image: load}}

``config`` names the config node that instantiates the stage (``_target_`` plus its
parameters); ``inputs`` maps the stage's ``run`` arguments to upstream node names;
``report: false`` keeps a helper node's files and figures out of the run folder.
"""
from __future__ import annotations

import importlib.metadata
import logging
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from pipeline.cache import Cache
from pipeline.code import code_digest
from pipeline.errors import UserError
from pipeline.hashing import hash_json
from pipeline.stage import Artifact, Stage

log = logging.getLogger(__name__)


@dataclass
class Node:
    name: str
    target: str
    params: dict[str, Any]
    inputs: dict[str, str]
    stage: Stage | None = None
    key: str = ""
    report: bool = True  # False: the node's files and figures stay out of the run folder


@dataclass
class Record:
    key: str
    status: str  # "hit" or "computed"
    seconds: float  # wall time spent on this node in this run
    compute_seconds: float  # time the stored result took to compute
    inputs: dict[str, str] = field(default_factory=dict)


def _library_versions(names: tuple[str, ...]) -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


class Graph:
    def __init__(self, nodes: list[Node], cache: Cache):
        self.nodes = {node.name: node for node in nodes}
        self.cache = cache
        self.lineage: dict[str, Record] = {}
        self._artifacts: dict[str, Artifact] = {}
        for node in nodes:
            for upstream in node.inputs.values():
                if upstream not in self.nodes or list(self.nodes).index(upstream) >= list(self.nodes).index(node.name):
                    raise UserError(f"stage {node.name!r} takes input from {upstream!r}, which is not an earlier stage")

    @classmethod
    def from_config(cls, stages: Mapping[str, Any], root: DictConfig, cache: Cache) -> "Graph":
        """Build the graph declared by ``stages``, reading each stage's config from ``root``."""
        nodes = []
        for name, spec in stages.items():
            config_path = spec["config"]
            stage_cfg = OmegaConf.select(root, config_path)
            if stage_cfg is None or "_target_" not in stage_cfg:
                raise UserError(f"stage {name!r} refers to config {config_path!r}, which has no _target_")
            params = OmegaConf.to_container(stage_cfg, resolve=True)
            target = params.pop("_target_")
            inputs = dict(spec.get("inputs") or {})
            nodes.append(Node(name=name, target=target, params=params, inputs=inputs, report=bool(spec.get("report", True))))
        return cls(nodes, cache)

    # -- keys --------------------------------------------------------------------
    def _instantiate(self, node: Node) -> Stage:
        if node.stage is None:
            try:
                node.stage = instantiate({"_target_": node.target, **node.params}, _convert_="all")
            except InstantiationException as error:
                # Hydra wraps what the constructor raised; a UserError is the stage's own
                # one-line reason, anything else means the parameters do not fit it.
                if isinstance(error.__cause__, UserError):
                    raise error.__cause__ from None
                reason = str(error.__cause__ or error).strip().splitlines()[0]
                raise UserError(f"stage {node.name!r} ({node.target}) rejects its parameters: {reason}") from error
        return node.stage

    def _key(self, node: Node) -> str:
        stage = self._instantiate(node)
        material = {
            "stage": node.name,
            "target": node.target,
            "version": type(stage).VERSION,
            "params": {k: v for k, v in node.params.items() if k not in type(stage).UNKEYED},
            "inputs": {arg: self.nodes[up].key for arg, up in sorted(node.inputs.items())},
            "fingerprint": stage.fingerprint(),
            "code": code_digest(type(stage).__module__),
        }
        return hash_json(material)

    # -- running -----------------------------------------------------------------
    def run(self) -> dict[str, Record]:
        """Decide every node's key and make sure its result is in the cache.

        Data is loaded only for nodes that must be computed (and their inputs). Every
        stage is instantiated first, so bad parameters fail before anything is computed.
        """
        for node in self.nodes.values():
            self._instantiate(node)
        for node in self.nodes.values():
            start = time.perf_counter()
            node.key = self._key(node)
            manifest = self.cache.manifest(node.key)
            if manifest is not None:
                status, compute_seconds = "hit", manifest.get("seconds", 0.0)
            else:
                status, compute_seconds = self._compute(node)
            self.lineage[node.name] = Record(
                key=node.key,
                status=status,
                seconds=time.perf_counter() - start,
                compute_seconds=compute_seconds,
                inputs={arg: self.nodes[up].key for arg, up in node.inputs.items()},
            )
            log.info("%-10s %s %s (%.2f s)", node.name, node.key[:12], status, self.lineage[node.name].seconds)
        return self.lineage

    def artifact(self, name: str) -> Artifact:
        """The artifact of node ``name`` (after ``run``), from memory or the cache."""
        if name not in self._artifacts:
            node = self.nodes[name]
            artifact = self.cache.load(node.key)
            if artifact is None:
                self._compute(node)
                artifact = self._artifacts.get(name) or self.cache.load(node.key)
                if artifact is None:
                    raise RuntimeError(f"stage {name!r} could not be stored in the cache at {self.cache.root}")
            self._artifacts[name] = artifact
        return self._artifacts[name]

    def _compute(self, node: Node) -> tuple[str, float]:
        with self.cache.lock(node.key):
            # Another process may have published it while we waited for the lock.
            manifest = self.cache.manifest(node.key)
            if manifest is not None:
                return "hit", manifest.get("seconds", 0.0)
            self.cache.discard(node.key)
            inputs = {arg: self.artifact(up) for arg, up in node.inputs.items()}
            stage = self._instantiate(node)
            start = time.perf_counter()
            artifact = stage.run(**inputs)
            seconds = time.perf_counter() - start
            self.cache.publish(
                node.key,
                artifact,
                {
                    "stage": node.name,
                    "target": node.target,
                    "version": type(stage).VERSION,
                    "code": code_digest(type(stage).__module__),
                    "params": node.params,
                    "inputs": {arg: self.nodes[up].key for arg, up in node.inputs.items()},
                    "libraries": _library_versions(getattr(stage, "LIBRARIES", ())),
                    "seconds": seconds,
                },
            )
            self._artifacts[node.name] = artifact
            return "computed", seconds

    def report(self, run_dir: Path) -> dict[str, Any]:
        """Let every stage write its files into ``run_dir``; return their merged metrics."""
        metrics: dict[str, Any] = {}
        for name, node in self.nodes.items():
            stage = self._instantiate(node)
            if not node.report or type(stage).report is Stage.report:
                continue
            metrics.update(stage.report(self.artifact(name), run_dir) or {})
        return metrics

    def lineage_json(self) -> dict[str, Any]:
        return {name: vars(record) for name, record in self.lineage.items()}


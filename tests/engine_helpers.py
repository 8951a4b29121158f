"""Tiny stages for engine tests: they record every computation in a log file."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline import Stage  # noqa: E402


class Source(Stage):
    VERSION = 1

    def __init__(self, log: str, value: float = 1.0, delay: float = 0.0):
        self.log, self.value, self.delay = log, value, delay

    def run(self):
        with open(self.log, "a") as handle:
            handle.write(f"source {os.getpid()}\n")
        time.sleep(self.delay)
        return {"data": np.full((4, 4), self.value, np.float32), "note": "source"}


class Scale(Stage):
    VERSION = 1

    def __init__(self, log: str, factor: float = 2.0):
        self.log, self.factor = log, factor

    def run(self, data):
        with open(self.log, "a") as handle:
            handle.write(f"scale {os.getpid()}\n")
        return {"data": data["data"] * self.factor}


def build_graph(cache_root: str, log: str, value: float = 1.0, factor: float = 2.0, delay: float = 0.0, lock="flock"):
    from pipeline.cache import Cache
    from pipeline.graph import Graph, Node

    nodes = [
        Node("source", "engine_helpers.Source", {"log": log, "value": value, "delay": delay}, {}),
        Node("scale", "engine_helpers.Scale", {"log": log, "factor": factor}, {"data": "source"}),
    ]
    return Graph(nodes, Cache(cache_root, lock_mode=lock))


if __name__ == "__main__":
    # python engine_helpers.py CACHE LOG OUT LOCK: run the graph once, save the result.
    cache_root, log, out, lock = sys.argv[1:5]
    graph = build_graph(cache_root, log, delay=0.5, lock=lock)
    graph.run()
    np.save(out, graph.artifact("scale")["data"])

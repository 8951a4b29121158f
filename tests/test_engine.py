"""The cached DAG engine: hits, selective recomputation, damage, concurrency."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import engine_helpers
from engine_helpers import build_graph
from pipeline.artifacts import read_artifact, write_artifact
from pipeline.hashing import hash_array, hash_json

HERE = Path(__file__).resolve().parent


def computations(log: Path) -> list[str]:
    return [line.split()[0] for line in log.read_text().splitlines()] if log.exists() else []


def test_second_run_is_all_hits_and_runs_no_stage_code(tmp_path, monkeypatch):
    log = tmp_path / "log"
    first = build_graph(str(tmp_path / "c"), str(log))
    assert {r.status for r in first.run().values()} == {"computed"}
    expected = first.artifact("scale")["data"]

    def forbidden(self, **inputs):
        raise AssertionError("stage code ran on a cached graph")

    monkeypatch.setattr(engine_helpers.Source, "run", forbidden)
    monkeypatch.setattr(engine_helpers.Scale, "run", forbidden)
    again = build_graph(str(tmp_path / "c"), str(log))
    assert {r.status for r in again.run().values()} == {"hit"}
    np.testing.assert_array_equal(again.artifact("scale")["data"], expected)
    assert computations(log) == ["source", "scale"]


def test_parameter_change_recomputes_only_downstream(tmp_path):
    log, cache = tmp_path / "log", str(tmp_path / "c")
    build_graph(cache, str(log)).run()
    lineage = build_graph(cache, str(log), factor=3.0).run()
    assert lineage["source"].status == "hit" and lineage["scale"].status == "computed"
    lineage = build_graph(cache, str(log), value=5.0, factor=3.0).run()
    assert lineage["source"].status == "computed" and lineage["scale"].status == "computed"
    assert computations(log) == ["source", "scale", "scale", "source", "scale"]


def test_version_bump_recomputes_stage_and_dependants(tmp_path, monkeypatch):
    log, cache = tmp_path / "log", str(tmp_path / "c")
    build_graph(cache, str(log)).run()
    monkeypatch.setattr(engine_helpers.Scale, "VERSION", 2)
    lineage = build_graph(cache, str(log)).run()
    assert (lineage["source"].status, lineage["scale"].status) == ("hit", "computed")
    monkeypatch.setattr(engine_helpers.Source, "VERSION", 2)
    lineage = build_graph(cache, str(log)).run()
    assert (lineage["source"].status, lineage["scale"].status) == ("computed", "computed")


@pytest.mark.parametrize("damage", ["truncate", "edit", "delete_manifest", "garbage_manifest"])
def test_damaged_entry_is_recomputed(tmp_path, damage):
    log, cache = tmp_path / "log", str(tmp_path / "c")
    graph = build_graph(cache, str(log))
    graph.run()
    good = graph.artifact("scale")["data"].copy()
    folder = graph.cache.entry_dir(graph.nodes["scale"].key)
    arrays = folder / "arrays.npz"
    if damage == "truncate":
        arrays.write_bytes(arrays.read_bytes()[:50])
    elif damage == "edit":
        data = bytearray(arrays.read_bytes())
        data[len(data) // 2] ^= 0xFF
        arrays.write_bytes(bytes(data))
    elif damage == "delete_manifest":
        (folder / "manifest.json").unlink()
    else:
        (folder / "manifest.json").write_text("{not json")
    again = build_graph(cache, str(log))
    lineage = again.run()
    assert (lineage["source"].status, lineage["scale"].status) == ("hit", "computed")
    np.testing.assert_array_equal(again.artifact("scale")["data"], good)
    assert again.cache.manifest(again.nodes["scale"].key) is not None


def test_damaged_upstream_is_recomputed_when_needed(tmp_path):
    log, cache = tmp_path / "log", str(tmp_path / "c")
    graph = build_graph(cache, str(log))
    graph.run()
    (graph.cache.entry_dir(graph.nodes["source"].key) / "arrays.npz").write_bytes(b"broken")
    # scale changes, so it needs the source's data, whose entry is broken.
    lineage = build_graph(cache, str(log), factor=7.0).run()
    assert lineage["scale"].status == "computed"
    assert computations(log).count("source") == 2


@pytest.mark.parametrize("lock", ["flock", "lockfile"])
def test_concurrent_processes_compute_a_key_once(tmp_path, lock):
    log, cache = tmp_path / "log", tmp_path / "c"
    procs = [
        subprocess.Popen([sys.executable, str(HERE / "engine_helpers.py"), str(cache), str(log), str(tmp_path / f"out{i}.npy"), lock])
        for i in range(4)
    ]
    assert all(p.wait(timeout=120) == 0 for p in procs)
    assert computations(log) == ["source", "scale"]
    results = [np.load(tmp_path / f"out{i}.npy") for i in range(4)]
    for result in results[1:]:
        np.testing.assert_array_equal(result, results[0])


def test_manifest_records_inputs_params_versions_and_checksums(tmp_path):
    graph = build_graph(str(tmp_path / "c"), str(tmp_path / "log"))
    graph.run()
    manifest = graph.cache.manifest(graph.nodes["scale"].key)
    assert manifest["inputs"] == {"data": graph.nodes["source"].key}
    assert manifest["params"]["factor"] == 2.0
    assert "python" in manifest["libraries"]
    assert "arrays.npz" in manifest["files"]
    assert len(manifest["files"]["arrays.npz"]["sha256"]) == 64


def test_artifacts_round_trip_without_pickle(tmp_path):
    artifact = {
        "floats": np.random.default_rng(0).random((3, 5)).astype(np.float32),
        "names": np.array(["a", "bé"]),
        "count": 3,
        "meta": {"x": [1, 2]},
        "picture.svg": "<svg/>",
    }
    names = write_artifact(artifact, tmp_path)
    back = read_artifact(tmp_path, names)
    assert set(back) == set(artifact)
    np.testing.assert_array_equal(back["floats"], artifact["floats"])
    assert back["names"].tolist() == ["a", "bé"] and back["picture.svg"] == "<svg/>"
    assert back["count"] == 3 and back["meta"] == {"x": [1, 2]}
    with pytest.raises((TypeError, ValueError)):
        write_artifact({"objects": np.array([object()])}, tmp_path / "x")


def test_hashes_are_canonical():
    assert hash_json({"a": 1, "b": [1.0, "x"]}) == hash_json({"b": [1.0, "x"], "a": 1})
    assert hash_json({"a": 1}) != hash_json({"a": 2})
    array = np.arange(6, dtype=np.float32)
    assert hash_array(array) != hash_array(array.reshape(2, 3))
    assert hash_array(array) != hash_array(array.astype(np.float64))
    assert hash_array(array.reshape(2, 3).T) == hash_array(np.ascontiguousarray(array.reshape(2, 3).T))

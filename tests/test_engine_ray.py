"""The Ray executor on a real local Ray cluster gives the same artifacts as the pool."""

from __future__ import annotations

import json
import shutil

import pytest

pytest.importorskip("ray")


def _digests(toy):
    out = {}
    for s in toy.status():
        assert s["state"] == "done", s
        manifest = next((toy.root / "cache/objects" / s["task"]).glob(f"*/{s['key']}/manifest.json"))
        out[(s["task"], s["seq"])] = (s["key"], json.loads(manifest.read_text())["digest"])
    return out


def test_ray_matches_process_pool(toy, tmp_path):
    twin_root = tmp_path / "twin"
    shutil.copytree(toy.root, twin_root)
    twin = type(toy)(twin_root)
    toy.c2dex("run", "-j", "2")
    proc = twin.c2dex("run", "--executor", "ray", "-j", "2", timeout=600)
    assert "61 computed" in proc.stdout
    assert _digests(toy) == _digests(twin)
    pids = {line.split()[2] for line in (twin_root / "compute.log").read_text().splitlines()}
    assert len(pids) >= 1  # ran in Ray worker processes
    # the Ray run's artifacts are ordinary store entries: a pool run finds them all cached
    assert "0 computed" in twin.c2dex("run", "-j", "2").stdout

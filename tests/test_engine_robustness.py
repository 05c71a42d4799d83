"""Crashes, concurrency, corruption and failures, with real processes and real files."""

from __future__ import annotations

import os
import signal
import time
from collections import Counter

from conftest import N_SEQ


def _wait_for(path, timeout=60.0):
    deadline = time.time() + timeout
    while not path.exists():
        assert time.time() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def test_kill_9_leaves_no_visible_artifact_and_next_run_completes(toy):
    proc = toy.popen("run", "-j", "1", env={"TOY_SLEEP": "60", "TOY_SLEEP_SEQ": "s05"})
    _wait_for(toy.root / "sleeping")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    combine = {s["seq"]: s["state"] for s in toy.status() if s["task"] == "combine"}
    assert combine["s05"] == "missing"
    leftovers = list((toy.root / "cache/tmp").iterdir())
    assert leftovers, "the killed task's temporary folder should still be there"
    toy.clear_log()
    toy.c2dex("run")
    assert all(s["state"] == "done" for s in toy.status())
    assert ("combine", "s05") in toy.log()
    key = next(s["key"] for s in toy.status() if s["task"] == "combine" and s["seq"] == "s05")
    assert not list((toy.root / "cache/tmp").glob(f"{key}.*"))


def test_two_concurrent_runs_compute_each_artifact_once(toy):
    env = {"TOY_SLEEP": "0.05"}
    a = toy.popen("run", "-j", "2", env=env)
    b = toy.popen("run", "-j", "2", env=env)
    assert a.wait(timeout=300) == 0, a.stderr.read()
    assert b.wait(timeout=300) == 0, b.stderr.read()
    counts = Counter(toy.log())
    assert len(counts) == 3 * N_SEQ + 1
    assert set(counts.values()) == {1}, [k for k, v in counts.items() if v > 1]


def _artifact(toy, task, seq):
    key = next(s["key"] for s in toy.status() if s["task"] == task and s["seq"] == seq)
    return next((toy.root / "cache/objects" / task).glob(f"*/{key}")), key


def test_corrupted_parquet_is_detected_and_recomputed(toy):
    toy.c2dex("run")
    folder, key = _artifact(toy, "transform", "s03")
    table = folder / "table.parquet"
    data = bytearray(table.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, different bytes
    table.write_bytes(bytes(data))
    statuses = {(s["task"], s["seq"]): s for s in toy.status()}
    assert statuses[("transform", "s03")]["state"] == "stale"
    assert statuses[("transform", "s03")]["reason"] == "damaged"
    toy.clear_log()
    toy.c2dex("run")
    assert toy.computed() == {"transform": 1}  # recomputed bytes are identical → cutoff
    assert all(s["state"] == "done" for s in toy.status())


def test_truncated_file_and_bad_manifest_are_recomputed(toy):
    toy.c2dex("run")
    folder, _ = _artifact(toy, "load", "s07")
    (folder / "table.parquet").write_bytes(b"PAR1")
    folder2, _ = _artifact(toy, "combine", "s08")
    (folder2 / "manifest.json").write_text("{not json")
    toy.clear_log()
    toy.c2dex("run")
    assert toy.computed() == {"load": 1, "combine": 1}


def test_one_failing_sequence_does_not_stop_the_others(toy):
    proc = toy.c2dex("run", "--traceback", env={"TOY_FAIL_SEQ": "s07"}, check=False)
    assert proc.returncode == 1
    assert "1 failed" in proc.stdout and "1 skipped" in proc.stdout
    assert "combine" in proc.stdout and "s07" in proc.stdout
    assert "ValueError: toy failure on s07" in proc.stdout
    states = Counter((s["task"], s["state"]) for s in toy.status())
    assert states[("combine", "done")] == N_SEQ - 1
    assert states[("summary", "missing")] == 1
    assert not list((toy.root / "cache/tmp").iterdir())  # the failed task cleaned up
    toy.c2dex("run")  # fixed: completes
    assert all(s["state"] == "done" for s in toy.status())


def test_inline_executor_gives_the_same_keys(toy):
    toy.c2dex("run", "--executor", "inline")
    keys = {(s["task"], s["seq"]): s["key"] for s in toy.status()}
    toy.clear_log()
    toy.c2dex("run", "-j", "2")
    assert toy.computed() == {}
    assert keys == {(s["task"], s["seq"]): s["key"] for s in toy.status()}

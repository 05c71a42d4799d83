"""Benchmarks run on a fresh clone (issue 22, item 11, for the two that did not): `bench_hoi`
and `bench_rl` at a tiny size, each making the SynthHOI sequence it needs, through the same
command line the Makefile's `bench-hoi` / `bench-rl` run, write their results with numbers."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from conftest import ROOT


def _bench(script: str, out, *args: str) -> dict:
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), "--out", str(out), *args],
                         cwd=ROOT, capture_output=True, text=True, timeout=900,
                         env={**os.environ, "MUJOCO_GL": "egl"})
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(out.read_text())


def test_bench_hoi_runs_on_its_own_sequence(tmp_path):
    result = _bench("bench_hoi.py", tmp_path / "hoi.json", "--iterations", "3", "--repeats", "1")
    assert result["iterations"] == 3 and result["targets"] > 0
    assert result["per_iteration_ms"] > 0 and result["ratio_iteration_to_bare_hand"] > 0


def test_bench_rl_runs_on_its_own_sequence(tmp_path):
    result = _bench("bench_rl.py", tmp_path / "rl.json", "--frames", "2", "--repeats", "2", "--no-train",
                    "--cem-budget", "1")
    assert result["blocks"] == 2 and result["seq"].startswith("synth3_dev/seq_0000")
    assert result["vecenv_physics_steps_per_s"] > 0 and result["rollout_physics_steps_per_s"] > 0
    # the planner: a pass simulated copy-frames, and the budget of 1 stopped it after its first pass
    assert result["cem_pass_copy_frames"] > 0 and result["cem_vs_rollout"] > 0
    assert result["cem_env_steps_budget"] == 1 and result["cem_env_steps"] >= 1
    assert result["cem_stopped"] in ("open loop tracks", "tracks", "budget")

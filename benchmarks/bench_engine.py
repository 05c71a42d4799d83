"""Engine benchmark: 1,000 sequences × 9 trivial tasks on the local process pool.

Writes results/bench/engine.json with
  cold_run_s            first run, everything computed (-j = cores)
  overhead_ms_per_task  (cold wall − Σ task-function time / workers) / tasks, in ms: the
                        wall-clock cost per task of scheduling, IPC, locking and publishing
  cached_run_s          median wall of a fully cached `c2dex run` (whole process)
  status_s              median wall of `c2dex status` (whole process)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import write_result

N_TASKS = 9

TASKS_PY = '''
import numpy as np


def first(ctx):
    return {"table": {"x": np.array([float(ctx.source.files["value"].read_text())])}}


def step(ctx):
    (name,) = ctx.inputs
    x = ctx.inputs[name].table()["x"]
    return {"table": {"x": x + 1.0}}
'''

DATASET_PY = '''
from pathlib import Path


def sequences(options):
    return sorted(p.stem for p in Path(options["root"]).glob("*.txt"))


def sources(seq, options):
    return {"value": Path(options["root"]) / f"{seq}.txt"}
'''


def make_project(root: Path, n_seq: int) -> None:
    (root / "tasks").mkdir(parents=True)
    (root / "datasets").mkdir()
    (root / "data").mkdir()
    (root / "tasks" / "bench.py").write_text(TASKS_PY)
    (root / "datasets" / "bench.py").write_text(DATASET_PY)
    for i in range(n_seq):
        (root / "data" / f"seq{i:04d}.txt").write_text(f"{i}\n")
    lines = ["datasets:", "  bench: {adapter: bench, root: data}", "params:", "  k: 1", "tasks:",
             "  t1: {fn: 'tasks/bench.py:first', inputs: [source]}"]
    for i in range(2, N_TASKS + 1):
        lines.append(f"  t{i}: {{fn: 'tasks/bench.py:step', inputs: [t{i - 1}]}}")
    (root / "pipeline.yaml").write_text("\n".join(lines) + "\n")


def timed(cmd: list[str], cwd: Path) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}")
    return wall, proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sequences", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default="results/bench/engine.json")
    args = parser.parse_args()
    workers = os.cpu_count() or 1
    c2dex = [sys.executable, "-m", "c2dex_flow.cli"]
    with tempfile.TemporaryDirectory(prefix="c2dex-bench-") as tmp:
        root = Path(tmp)
        make_project(root, args.sequences)
        cold, out = timed([*c2dex, "run", "-j", str(workers), "--no-progress"], root)
        n = args.sequences * N_TASKS
        assert f"{n} computed" in out, out
        fn_total = sum(json.loads(p.read_text())["timings"]["fn_s"]
                       for p in (root / "cache" / "objects").glob("*/*/*/manifest.json"))
        cached = [timed([*c2dex, "run", "--no-progress"], root) for _ in range(args.repeats)]
        assert all(f"{n} cached" in o for _, o in cached), cached[0][1]
        status = [timed([*c2dex, "status"], root)[0] for _ in range(args.repeats)]
        python_start = [timed([sys.executable, "-c", "pass"], root)[0] for _ in range(args.repeats)]
    result = {
        "sequences": args.sequences, "tasks_per_sequence": N_TASKS, "task_runs": n,
        "workers": workers, "repeats": args.repeats,
        "cold_run_s": round(cold, 3),
        "task_fn_total_s": round(fn_total, 3),
        "overhead_ms_per_task": round((cold - fn_total / workers) / n * 1e3, 3),
        "cached_run_s": round(statistics.median(w for w, _ in cached), 3),
        "status_s": round(statistics.median(status), 3),
        "python_startup_s": round(statistics.median(python_start), 3),
        "goals": {"cached_run_s": 2.0, "status_s": 2.0, "overhead_ms_per_task": 5.0},
        "machine": {"cpus": workers},
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()

"""The `global` scope: a task run once per parameter values and code (not per sequence, variant
or dataset), read by sequence tasks — e.g. a model trained once per robot hand."""

from __future__ import annotations

import json

import pytest
from conftest import N_SEQ

from c2dex_flow.flow.config import load_pipeline
from c2dex_flow.flow.errors import PipelineError

TASKS = '''"""Global-scope toy tasks."""

import numpy as np
from c2dex_flow.flow.errors import NotAvailable
from c2dex_tasks.toy import _log


def calibrate(ctx):
    _log(ctx)
    assert ctx.seq is None and ctx.dataset == "" and ctx.variant is None
    if ctx.params["calibrate.factor"] < 0:
        raise NotAvailable("no calibration for a negative factor")
    np.savez(ctx.out.path("model.npz"), factor=np.float64(ctx.params["calibrate.factor"]))


def scaled(ctx):
    _log(ctx)
    model = ctx.input("calibrate")
    factor = 1.0 if model is None else float(np.load(model.file("model.npz"))["factor"])
    return {"table": {"x": ctx.input("combine").table()["x"] * factor}}


def scaled_sum(ctx):
    _log(ctx)
    rows = [(seq, float(a.table()["x"].sum())) for seq, a in sorted(ctx.input("scaled").items())]
    ctx.out.write_csv("scaled.csv", ["seq", "total"], rows, float_format="{}")
'''

PIPELINE = '''
  calibrate:
    fn: tasks/shared.py:calibrate
    scope: global
    params: [calibrate.factor]
  scaled:
    fn: tasks/shared.py:scaled
    inputs: [combine, calibrate]
    optional: [calibrate]
  scaled_sum:
    fn: tasks/shared.py:scaled_sum
    scope: aggregate
    inputs: [scaled]
    export: {scaled.csv: "results/{dataset}/{variant}/scaled.csv"}
'''


@pytest.fixture
def shared(toy):
    (toy.root / "tasks" / "shared.py").write_text(TASKS)
    toy.edit("pipeline.yaml", "  summary: {precision: 3}\n",
             "  summary: {precision: 3}\n  calibrate: {factor: 2.0}\n")
    toy.edit("pipeline.yaml", "    root: data\n",
             "    root: data\n  toy2:\n    adapter: toy\n    root: data2\n")
    toy.edit("pipeline.yaml", "defaults: {targets: [all]}",
             PIPELINE.rstrip("\n") + "\ndefaults: {targets: [all]}")
    (toy.root / "data2").mkdir()
    for i in range(3):
        (toy.root / "data2" / f"t{i}.txt").write_text(f"{10 + i}\n")
    return toy


def _totals(toy, dataset="toy", variant="base") -> dict[str, float]:
    lines = (toy.root / f"results/{dataset}/{variant}/scaled.csv").read_text().splitlines()[1:]
    return {seq: float(v) for seq, v in (line.split(",") for line in lines)}


def test_runs_once_for_all_sequences_and_is_read(shared):
    shared.c2dex("run", "scaled_sum", "-j", "2")
    assert shared.computed() == {"load": N_SEQ, "transform": N_SEQ, "combine": N_SEQ,
                                 "calibrate": 1, "scaled": N_SEQ, "scaled_sum": 1}
    # s03: combine x = 2·(3..6) + 1 = 7, 9, 11, 13 → ×2
    assert _totals(shared)["s03"] == 80.0
    assert "0 computed" in shared.c2dex("run", "scaled_sum").stdout
    status = {(s["task"], s["seq"]): s for s in shared.status("scaled_sum")}
    assert status[("calibrate", None)]["state"] == "done"
    show = shared.c2dex("show", "calibrate").stdout
    assert "file model.npz" in show


def test_shared_by_variants_and_datasets(shared):
    shared.c2dex("run", "scaled_sum", "--variant", "base", "--variant", "shifted")
    counts = shared.computed()
    assert counts["calibrate"] == 1 and counts["scaled"] == 2 * N_SEQ
    shared.c2dex("run", "scaled_sum", "--dataset", "toy2")
    assert shared.computed() == {"load": 3, "transform": 3, "combine": 3, "scaled": 3,
                                 "scaled_sum": 1}   # no calibrate: toy's artifact is reused
    keys = {s["key"] for d in ("toy", "toy2") for s in shared.status("calibrate", "--dataset", d)}
    assert len(keys) == 1
    # a --seq subset run reads the same artifact (its key does not depend on the sequences)
    shared.c2dex("run", "scaled", "--seq", "s01", "--set", "combine.offset=9.0")
    assert shared.computed() == {"combine": 1, "scaled": 1}


def test_param_change_recomputes_it_and_its_readers(shared):
    shared.c2dex("run", "scaled_sum")
    shared.clear_log()
    status = {s["task"]: s for s in shared.status("scaled_sum", "--set", "calibrate.factor=3.0")}
    assert status["calibrate"]["state"] == "stale" and status["calibrate"]["reason"] == "params"
    assert status["combine"]["state"] == "done"
    explain = shared.c2dex("explain", "calibrate", "--set", "calibrate.factor=3.0").stdout
    assert "params: calibrate.factor: 2.0 → 3.0" in explain
    shared.c2dex("run", "scaled_sum", "--set", "calibrate.factor=3.0")
    assert shared.computed() == {"calibrate": 1, "scaled": N_SEQ, "scaled_sum": 1}
    assert _totals(shared)["s03"] == 120.0
    # code: an edit of the global task's function recomputes it
    shared.edit("tasks/shared.py", "factor=np.float64(", "factor=1.0 * np.float64(")
    shared.c2dex("run", "scaled_sum")
    assert shared.computed() == {"calibrate": 1}   # identical output: early cutoff


def test_unavailable_global_input_is_optional(shared):
    shared.c2dex("run", "scaled_sum", "--set", "calibrate.factor=-1.0")
    assert shared.computed()["calibrate"] == 1
    assert _totals(shared)["s03"] == 40.0   # factor 1: the reader saw None


def test_gc_keeps_it(shared):
    shared.c2dex("run", "scaled_sum")
    shared.c2dex("gc", "--keep", "0")
    assert "0 computed" in shared.c2dex("run", "scaled_sum").stdout


def test_ray_executor(shared):
    pytest.importorskip("ray")
    proc = shared.c2dex("run", "scaled_sum", "--executor", "ray", "-j", "2", timeout=600)
    assert f"{4 * N_SEQ + 2} computed" in proc.stdout
    assert shared.computed()["calibrate"] == 1
    assert _totals(shared)["s03"] == 80.0


def _load_error(toy, old: str, new: str) -> str:
    toy.edit("pipeline.yaml", old, new)
    with pytest.raises(PipelineError) as info:
        load_pipeline(toy.root / "pipeline.yaml")
    assert "\n" not in str(info.value)
    return str(info.value)


@pytest.mark.parametrize(("old", "new", "message"), [
    ("    scope: global\n    params: [calibrate.factor]\n",
     "    scope: global\n    inputs: [combine]\n    params: [calibrate.factor]\n",
     "tasks.calibrate.inputs: a global task cannot read the sequence task 'combine'"),
    ("    scope: global\n    params: [calibrate.factor]\n",
     "    scope: global\n    inputs: [source]\n    params: [calibrate.factor]\n",
     "tasks.calibrate.inputs: 'source' is only for sequence tasks"),
    ("    scope: global\n    params: [calibrate.factor]\n",
     "    scope: global\n    inputs: [summary]\n    params: [calibrate.factor]\n",
     "tasks.calibrate.inputs: a global task cannot read the aggregate task 'summary'"),
    ("inputs: [combine, calibrate]\n    optional: [calibrate]", "inputs: [combine, compare]",
     "tasks.scaled.inputs: a sequence task cannot read the report task 'compare'"),
    ("inputs: [combine, calibrate]\n    optional: [calibrate]", "inputs: [combine, summary]",
     "tasks.scaled.inputs: a sequence task cannot read the aggregate task 'summary'"),
    ("    scope: global\n", "    scope: global\n    export: {model.npz: \"results/{dataset}/m.npz\"}\n",
     "unknown field {dataset} for a global task"),
])
def test_config_errors(shared, old, new, message):
    msg = _load_error(shared, old, new)
    assert message in msg


def test_manifest_has_no_dataset_in_its_key(shared):
    shared.c2dex("run", "calibrate")
    (manifest,) = (shared.root / "cache/objects/calibrate").glob("*/*/manifest.json")
    parts = json.loads(manifest.read_text())["parts"]
    assert "dataset" not in parts and "seq" not in parts and "variant" not in parts
    assert parts["scope"] == "global" and parts["params"] == {"calibrate.factor": 2.0}

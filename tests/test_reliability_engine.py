"""Issue 12 (engine items): each test reproduces a reported failure with real processes and files."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter

import numpy as np
import pytest
from conftest import N_SEQ

from c2dex_flow.flow.config import load_pipeline
from c2dex_flow.flow.context import ArtifactWriter
from c2dex_flow.flow.errors import PipelineError
from c2dex_flow.flow.tables import read_table, write_table

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _key(toy, task, seq):
    return next(s["key"] for s in toy.status() if s["task"] == task and s["seq"] == seq)


def _folder(toy, task, key):
    return toy.root / "cache/objects" / task / key[:2] / key


def _one_line_exit_2(proc, *needles):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("c2dex: error:")]
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# -- item 2: no writes outside the artifact / results folders -------------------------------


def test_item02_writer_refuses_paths_that_leave_the_artifact(tmp_path):
    out = ArtifactWriter(tmp_path / "art", {})
    (tmp_path / "art").mkdir()
    for bad in ("../x.png", "frames/../../x.png", "/tmp/x.png", "frames/000000.png/../../../x"):
        with pytest.raises(ValueError, match="leaves the artifact's folder"):
            out.path(bad)
    assert out.path("frames/000000.png").parent.is_dir()
    assert not (tmp_path / "x.png").exists()


def test_item02_image_format_and_export_paths_are_checked_at_load(toy):
    with pytest.raises(PipelineError, match=r"frames.image_format: must be one of jpg, png"):
        load_pipeline(ROOT / "pipeline.yaml", ["frames.image_format=png/../../../x.png"])
    toy.edit("pipeline.yaml", '"results/{dataset}/compare.csv"', '"results/../../compare.csv"')
    with pytest.raises(PipelineError, match=r"tasks.compare.export: .* must be a path inside the results"):
        load_pipeline(toy.root / "pipeline.yaml")


# -- item 3: sequence ids are one folder name, for every adapter ---------------------------


def test_item03_sequence_ids_with_dotdot_are_refused(toy):
    (toy.root / "datasets/evil.py").write_text(
        "def sequences(options):\n    return ['ok', 's__a/../../x']\n\n"
        "def sources(seq, options):\n    return {}\n")
    toy.edit("pipeline.yaml", "    adapter: toy\n", "    adapter: evil\n")
    proc = toy.c2dex("run", check=False)
    _one_line_exit_2(proc, "sequence id 's__a/../../x'", "not a single folder name")


# -- item 4: empty tables round-trip ---------------------------------------------------------


def test_item04_zero_row_tables_with_tensor_columns_round_trip(tmp_path):
    path = tmp_path / "t.parquet"
    write_table(path, {"frame": np.zeros(0, np.int64), "point": np.zeros((0, 3), np.float32),
                       "R": np.zeros((0, 3, 3)), "name": np.array([], dtype=str)})
    back = read_table(path)
    assert back["point"].shape == (0, 3) and back["point"].dtype == np.float32
    assert back["R"].shape == (0, 3, 3) and back["frame"].shape == (0,) and back["name"] == []


# -- item 5: one dead worker fails its node only ---------------------------------------------


def _wait_pid(path, old=None, timeout=120.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.exists():
            text = path.read_text().strip()
            if text and text != old:
                return text
        time.sleep(0.05)
    raise AssertionError(f"{path} never showed a new pid")


def test_item05_kill_9_of_a_pool_worker_fails_that_node_and_the_run_goes_on(toy):
    proc = toy.popen("run", "-j", "2", env={"TOY_SLEEP": "120", "TOY_SLEEP_SEQ": "s05"})
    marker = toy.root / "sleeping"
    pid = _wait_pid(marker)
    os.kill(int(pid), signal.SIGKILL)  # what the OOM killer does
    pid2 = _wait_pid(marker, pid)      # rerun alone: it dies again, so it is the culprit
    os.kill(int(pid2), signal.SIGKILL)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, out + err
    assert "1 failed" in out and "worker process died" in out and "s05" in out, out
    states = Counter((s["task"], s["state"]) for s in toy.status())
    assert states[("combine", "done")] == N_SEQ - 1


# -- item 6: bit rot is detected, repaired, never exported ----------------------------------


def _rot(path):
    """Flip one byte keeping size and mtime (what bit rot looks like to a stat check)."""
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_item06_damaged_input_is_recomputed_not_failed_on_every_rerun(toy):
    toy.c2dex("run")
    key = _key(toy, "transform", "s03")
    _rot(_folder(toy, "transform", key) / "table.parquet")
    toy.clear_log()
    proc = toy.c2dex("run", "--set", "combine.offset=2.0", check=False)  # combine reads transform
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert toy.computed()["transform"] == 1
    again = toy.c2dex("run", "--set", "combine.offset=2.0")
    assert " 0 computed" in again.stdout


def test_item06_two_readers_of_one_damaged_input_share_its_repair(toy):
    both = ("--variant", "base", "--variant", "shifted")
    toy.c2dex("run", *both)
    _rot(_folder(toy, "transform", _key(toy, "transform", "s03")) / "table.parquet")
    toy.clear_log()
    proc = toy.c2dex("run", *both, "-j", "2", "--set", "combine.label=z", check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert toy.computed()["transform"] == 1


def test_item06_damaged_export_is_recomputed_not_copied(toy):
    toy.c2dex("run")
    good = (toy.root / "results/toy/base/summary.csv").read_text()
    key = next(s["key"] for s in toy.status() if s["task"] == "summary")
    _rot(_folder(toy, "summary", key) / "summary.csv")
    (toy.root / "results/toy/base/summary.csv").unlink()
    toy.clear_log()
    toy.c2dex("run")
    assert toy.computed() == {"summary": 1}
    assert (toy.root / "results/toy/base/summary.csv").read_text() == good


def test_item06_verify_finds_and_recomputes_bit_rot(toy):
    toy.c2dex("run")
    key = _key(toy, "load", "s02")
    _rot(_folder(toy, "load", key) / "table.parquet")
    assert all(s["state"] == "done" for s in toy.status())  # a stat check cannot see it
    toy.clear_log()
    proc = toy.c2dex("verify")
    assert "1 damaged" in proc.stdout and f"load/{key}" in proc.stdout
    assert toy.computed() == {"load": 1}
    assert "0 damaged" in toy.c2dex("verify").stdout


# -- item 7: missing or empty dataset root ---------------------------------------------------


@pytest.mark.parametrize("command", ["run", "status", "explain", "gc"])
def test_item07_missing_root_is_one_line_exit_2(toy, command):
    args = [command, "--set", "datasets.toy.root=nowhere"]
    if command == "explain":
        args += ["transform", "--seq", "s00"]
    proc = toy.c2dex(*args, check=False)
    if command == "gc":  # gc keeps what it cannot list and says so
        assert proc.returncode == 0 and "Traceback" not in proc.stderr
        assert "keeping all of dataset 'toy'" in proc.stdout
        return
    _one_line_exit_2(proc, "nowhere", "has no sequences")


def test_item07_missing_synth_root_of_the_real_pipeline(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "c2dex_flow.cli", "status", "--pipeline",
                           str(ROOT / "pipeline.yaml"), "--set", f"datasets.synth.root={tmp_path / 'no'}"],
                          capture_output=True, text=True, timeout=300)
    _one_line_exit_2(proc, "SynthHOI folder not found", "c2dex synth")


def test_item07_empty_root_overwrites_nothing(toy):
    toy.c2dex("run")
    table = toy.root / "results/toy/compare.csv"
    before = table.read_text() if table.exists() else None
    (toy.root / "empty").mkdir()
    proc = toy.c2dex("run", "report", "--set", "datasets.toy.root=empty", check=False)
    _one_line_exit_2(proc, "empty", "has no sequences")
    assert (table.read_text() if table.exists() else None) == before


# -- item 8: results do not clobber each other -----------------------------------------------


def test_item08_sidecar_subset_runs_and_stale_files(toy):
    toy.edit("pipeline.yaml", "    inputs: [load]\n",
             "    inputs: [load]\n    export: {table.parquet: \"results/{dataset}/per_seq/{seq}.parquet\"}\n")
    toy.c2dex("run", "all", "report")
    table = toy.root / "results/toy/compare.csv"
    whole = table.read_text()
    side = json.loads((toy.root / "results/toy/compare.csv.json").read_text())
    assert len(side["sequences"]) == N_SEQ and side["variants"] == ["base"]
    assert {"root", "params_digest", "time", "key"} <= set(side)
    toy.c2dex("run", "report", "--seq", "s01", "s02", "--set", "combine.offset=9.0")
    assert table.read_text() == whole  # a subset never overwrites the whole-dataset table
    (toy.root / "data/s19.txt").unlink()
    assert (toy.root / "results/toy/per_seq/s19.parquet").exists()
    toy.c2dex("run", "all", "report")
    assert not (toy.root / "results/toy/per_seq/s19.parquet").exists()
    assert (toy.root / "results/toy/per_seq/s18.parquet").exists()
    assert len(json.loads((toy.root / "results/toy/compare.csv.json").read_text())["sequences"]) == N_SEQ - 1


def test_item08_paths_results_is_honoured(toy):
    toy.edit("pipeline.yaml", "results: results}", "results: out}")
    toy.c2dex("run", "report")
    assert (toy.root / "out/toy/compare.csv").is_file()
    assert not (toy.root / "results").exists()


# -- item 14: export templates and missing exports -----------------------------------------


def test_item14_bad_export_template_is_refused_at_load(toy):
    toy.edit("pipeline.yaml", '"results/{dataset}/compare.csv"', '"results/{foo}/compare.csv"')
    with pytest.raises(PipelineError, match=r"tasks.compare.export: export 'results/\{foo\}/compare.csv': "
                                            r"unknown field \{foo\} for a report task"):
        load_pipeline(toy.root / "pipeline.yaml")


def test_item14_an_export_the_task_does_not_write_fails_that_node_only(toy):
    toy.edit("pipeline.yaml", "export: {compare.csv:", "export: {nothing.csv:")
    toy.edit("pipeline.yaml", "compare.csv\"}", "nothing.csv\"}")
    proc = toy.c2dex("run", "all", "report", check=False)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "1 failed" in proc.stdout and "did not write its declared export 'nothing.csv'" in proc.stdout
    assert all(s["state"] == "done" for s in toy.status("all"))
    assert not list((toy.root / "cache/objects").glob("compare/*/*"))  # nothing half-published


# -- item 15: options, one line at load --------------------------------------------------------


def test_item15_dataset_option_typo_and_kind(toy):
    proc = toy.c2dex("status", "--set", "datasets.toy.roott=data", check=False)
    _one_line_exit_2(proc, "datasets.toy.roott: unknown option for adapter 'toy'")
    (toy.root / "datasets/toy.py").write_text((toy.root / "datasets/toy.py").read_text().replace(
        'OPTIONS = {"root": "path"}', 'OPTIONS = {"root": "path", "limit": "count"}'))
    proc = toy.c2dex("status", "--set", "datasets.toy.limit=abc", check=False)
    _one_line_exit_2(proc, "datasets.toy.limit: expected a whole number ≥ 1, got 'abc'")


def test_item15_real_pipeline_rejects_typo_limit_and_bad_values(tmp_path):
    def status(*sets):
        args = [sys.executable, "-m", "c2dex_flow.cli", "status", "--pipeline", str(ROOT / "pipeline.yaml")]
        for s in sets:
            args += ["--set", s]
        return subprocess.run(args, capture_output=True, text=True, timeout=300)

    _one_line_exit_2(status("datasets.synth.limitt=1"), "datasets.synth.limitt: unknown option")
    _one_line_exit_2(status("datasets.synth.limit=abc"), "datasets.synth.limit: expected a whole number")
    _one_line_exit_2(status("hoi.iterations=-5"), "hoi.iterations: must be ≥ 0, got -5")
    assert load_pipeline(ROOT / "pipeline.yaml", ["hoi.lr=1e-3"]).params["hoi"]["lr"] == 0.001


def test_item15_yaml_duplicates_and_floats(toy):
    toy.edit("pipeline.yaml", "  summary: {precision: 3}\n",
             "  summary: {precision: 3}\n  load: {repeat: 5}\n")
    with pytest.raises(PipelineError, match=r"pipeline.yaml: line 11 invalid YAML: duplicate key 'load'"):
        load_pipeline(toy.root / "pipeline.yaml")
    toy.edit("pipeline.yaml", "  load: {repeat: 5}\n", "")
    toy.edit("pipeline.yaml", "offset: 1.0", "offset: 1e-3")
    assert load_pipeline(toy.root / "pipeline.yaml").params["combine"]["offset"] == 0.001


def test_item15_checks_section(toy):
    toy.edit("pipeline.yaml", "defaults:", "checks: {load.repeat: {min: 1}}\ndefaults:")
    with pytest.raises(PipelineError, match=r"--set: load.repeat: must be ≥ 1, got -5"):
        load_pipeline(toy.root / "pipeline.yaml", ["load.repeat=-5"])
    toy.edit("pipeline.yaml", "shifted: {combine.offset: 5.0}", "shifted: {load.repeat: 0}")
    with pytest.raises(PipelineError, match=r"variants.shifted: load.repeat: must be ≥ 1, got 0"):
        load_pipeline(toy.root / "pipeline.yaml")


def test_item15_a_nullable_check_allows_null_and_still_checks_numbers():
    from c2dex_flow.flow.params import parse_checks

    params = {"seg": {"eps": None, "n": 3}}
    eps, n = parse_checks("checks", {"seg": {"eps": {"above": 0, "nullable": True}, "n": {"min": 1}}}, params)
    assert eps.problem(None) is None and eps.problem(0.01) is None
    assert eps.problem(-1.0) == "must be > 0, got -1.0"
    assert n.problem(None) == "must be a number, got null None"
    with pytest.raises(PipelineError, match=r"checks.seg.eps.nullable: expected true or false, got 1"):
        parse_checks("checks", {"seg": {"eps": {"above": 0, "nullable": 1}}}, params)


def test_item15_every_refused_value_is_named_at_once(toy):
    checks = "checks: {load.repeat: {min: 1}, combine.offset: {above: 0}}\n"
    toy.edit("pipeline.yaml", "defaults:", checks + "defaults:")
    with pytest.raises(PipelineError) as err:
        load_pipeline(toy.root / "pipeline.yaml", ["load.repeat=-5", "combine.offset=-1"])
    message = str(err.value)
    assert "\n" not in message
    assert "load.repeat: must be ≥ 1, got -5" in message and "combine.offset: must be > 0, got -1" in message


@pytest.mark.parametrize("jobs", ["0", "-3", "two"])
def test_item15_bad_job_counts_are_refused(toy, jobs):
    proc = toy.c2dex("run", "-j", jobs, check=False)
    assert proc.returncode == 2 and "expected a whole number ≥ 1" in proc.stderr


def test_item15_task_function_outside_tasks_or_missing(toy):
    (toy.root / "elsewhere.py").write_text("def load(ctx):\n    pass\n")
    toy.edit("pipeline.yaml", "fn: tasks/toy.py:load", "fn: elsewhere.py:load")
    with pytest.raises(PipelineError, match=r"tasks.load.fn: .*elsewhere.py: outside the tasks folder"):
        load_pipeline(toy.root / "pipeline.yaml")
    toy.edit("pipeline.yaml", "fn: elsewhere.py:load", "fn: tasks/toy.py:lod")
    with pytest.raises(PipelineError, match=r"tasks.load.fn: .*toy.py: no function 'lod'"):
        load_pipeline(toy.root / "pipeline.yaml")


# -- item 16: explain shows the real difference; a lock wait says what it waits for ----------


def test_item16_explain_names_the_changed_leaf(toy):
    toy.edit("pipeline.yaml", 'label: "a"', 'label: "' + "x" * 80 + 'a"')
    toy.c2dex("run")
    out = toy.c2dex("explain", "combine", "--seq", "s01", "--set", "combine.label=" + "x" * 80 + "b").stdout
    line = next(ln for ln in out.splitlines() if "params: combine.label" in ln)
    old, new = line.split("→")
    assert old.strip() != new.strip() and old.strip().endswith("a") and new.strip().endswith("b"), line


def test_item16_lock_wait_names_the_holder(toy):
    toy.c2dex("run")
    key = _key(toy, "combine", "s04")
    import shutil

    shutil.rmtree(_folder(toy, "combine", key))
    lock = toy.root / "cache/locks" / f"{key}.lock"
    with open(lock, "a+") as handle:  # a stopped run holding the lock
        fcntl.flock(handle, fcntl.LOCK_EX)
        handle.write("pid 4242 on elsewhere since 2026-01-01 00:00:00\n")
        handle.flush()
        proc = toy.popen("run", "-j", "1")
        time.sleep(6.0)  # the run reaches the node and waits
        assert proc.poll() is None
        fcntl.flock(handle, fcntl.LOCK_UN)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, out + err
    assert f"waiting for the lock of {key}, held by pid 4242 on elsewhere" in err, err


# -- item 19: optional inputs and unavailable outputs ------------------------------------------

TRUTH = '''\
import numpy as np
from c2dex_flow.flow.errors import NotAvailable


def truth(ctx):
    if int(ctx.seq[1:]) % 2:
        raise NotAvailable("no ground truth for odd sequences")
    return {"table": {"x": np.ones(1)}}


def score(ctx):
    t = ctx.input("truth")
    return {"table": {"has_truth": np.array([t is not None])}}


def strict(ctx):
    return {"table": {"x": ctx.input("truth").table()["x"]}}
'''


def test_item19_optional_input_runs_without_it_and_required_becomes_unavailable(toy):
    (toy.root / "tasks/truth.py").write_text(TRUTH)
    text = (toy.root / "pipeline.yaml").read_text()
    text = text.replace("targets:\n  all:", "targets:\n  eval: [score, strict]\n  all:")
    text = text.replace("  compare:\n", "  truth: {fn: tasks/truth.py:truth, inputs: [source]}\n"
                        "  score: {fn: tasks/truth.py:score, inputs: [combine, truth], optional: [truth]}\n"
                        "  strict: {fn: tasks/truth.py:strict, inputs: [truth]}\n  compare:\n")
    (toy.root / "pipeline.yaml").write_text(text)
    proc = toy.c2dex("run", "eval")
    assert "unavailable (strict, truth)" in proc.stdout, proc.stdout
    assert " 0 failed, 0 skipped" in proc.stdout
    states = Counter((s["task"], s["state"]) for s in toy.status("eval"))
    assert states[("score", "done")] == N_SEQ and states[("strict", "done")] == N_SEQ
    again = toy.c2dex("run", "eval")
    assert " 0 computed" in again.stdout


def test_item19_a_target_may_not_hide_a_task(toy):
    toy.edit("pipeline.yaml", "  report: [compare]", "  load: [compare]")
    with pytest.raises(PipelineError, match=r"targets.load: a target may not have a task's name"):
        load_pipeline(toy.root / "pipeline.yaml")

"""Each kind of bad pipeline.yaml or override gives a precise one-line error."""

from __future__ import annotations

import re

import pytest

from c2dex_flow.flow.config import load_pipeline
from c2dex_flow.flow.errors import PipelineError


def _error(toy, old: str, new: str, overrides=()) -> str:
    toy.edit("pipeline.yaml", old, new)
    with pytest.raises(PipelineError) as info:
        load_pipeline(toy.root / "pipeline.yaml", overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_valid_pipeline_loads(toy):
    p = load_pipeline(toy.root / "pipeline.yaml")
    assert list(p.tasks) == ["load", "transform", "combine", "summary", "compare"]
    assert p.tasks["compare"].scope == "report" and p.default_targets == ("all",)
    assert p.variant_params("shifted")["combine"]["offset"] == 5.0
    assert p.tasks["summary"].scope == "aggregate"


def test_unknown_input(toy):
    msg = _error(toy, "inputs: [load]", "inputs: [lod]")
    assert "pipeline.yaml: tasks.transform.inputs: unknown input 'lod'" in msg


def test_cycle(toy):
    msg = _error(toy, "inputs: [load]", "inputs: [combine]")
    assert re.search(r"pipeline.yaml: tasks: cycle (\w+ → )+\w+", msg)
    assert "transform" in msg and "combine" in msg


def test_unknown_parameter_key(toy):
    msg = _error(toy, "params: [summary.precision]", "params: [summary.precison]")
    assert ("tasks.summary.params: unknown parameter 'summary.precison'; did you mean "
            "'summary.precision'?") in msg


def test_wrong_type_in_variant(toy):
    msg = _error(toy, "shifted: {combine.offset: 5.0}", "shifted: {combine.offset: five}")
    assert "variants.shifted: combine.offset: expected float, got str 'five'" in msg


def test_unknown_parameter_in_variant(toy):
    msg = _error(toy, "shifted: {combine.offset: 5.0}", "shifted: {combine.ofset: 5.0}")
    assert "variants.shifted: combine.ofset: unknown parameter; did you mean 'combine.offset'?" in msg


def test_override_errors(toy):
    with pytest.raises(PipelineError, match=r"--set: load.repeat: expected int, got str 'many'"):
        load_pipeline(toy.root / "pipeline.yaml", ["load.repeat=many"])
    with pytest.raises(PipelineError, match=r"--set: nope.x: unknown parameter"):
        load_pipeline(toy.root / "pipeline.yaml", ["nope.x=1"])
    with pytest.raises(PipelineError, match=r"--set: load.repaet: unknown parameter; did you mean 'load.rep"):
        load_pipeline(toy.root / "pipeline.yaml", ["load.repaet=2"])
    with pytest.raises(PipelineError, match=r"--set: 'load.repeat': expected KEY=VALUE"):
        load_pipeline(toy.root / "pipeline.yaml", ["load.repeat"])
    with pytest.raises(PipelineError, match=r"unknown dataset 'nope'"):
        load_pipeline(toy.root / "pipeline.yaml", ["datasets.nope.root=/x"])
    p = load_pipeline(toy.root / "pipeline.yaml", ["combine.offset=3", "datasets.toy.root=/x"])
    assert p.params["combine"]["offset"] == 3.0 and p.datasets["toy"].options["root"] == "/x"


def test_missing_function_file_and_bad_scope(toy):
    msg = _error(toy, "fn: tasks/toy.py:load", "fn: tasks/missing.py:load")
    assert "tasks.load.fn:" in msg and "missing.py: no such file" in msg
    toy.edit("pipeline.yaml", "fn: tasks/missing.py:load", "fn: tasks/toy.py:load")
    msg = _error(toy, "scope: aggregate", "scope: globl")
    assert "tasks.summary.scope: expected one of sequence, aggregate, report, global, got 'globl'" in msg


def test_invalid_yaml_names_the_line(toy):
    msg = _error(toy, "targets:", "targets: [oops")
    assert "pipeline.yaml: line" in msg and "invalid YAML" in msg


def test_unknown_section_and_task_field(toy):
    msg = _error(toy, "targets:", "targetz:")
    assert "targetz: unknown section" in msg
    toy.edit("pipeline.yaml", "targetz:", "targets:")
    msg = _error(toy, "    inputs: [load]\n", "    inputs: [load]\n    input: [x]\n")
    assert "tasks.transform.input: unknown field" in msg


def test_cli_prints_one_line_and_exits_2(toy):
    toy.edit("pipeline.yaml", "inputs: [load]", "inputs: [lod]")
    proc = toy.c2dex("run", check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("c2dex: error: ") and "unknown input 'lod'" in lines[0]


def test_cli_unknown_target_and_sequence(toy):
    proc = toy.c2dex("run", "nosuch", check=False)
    assert proc.returncode == 2 and "unknown task or target 'nosuch'" in proc.stderr
    assert "did you mean" not in proc.stderr                   # nothing close: no guess
    proc = toy.c2dex("run", "sumary", check=False)
    assert proc.returncode == 2 and "unknown task or target 'sumary'; did you mean 'summary'?" in proc.stderr
    proc = toy.c2dex("run", "--dataset", "tyo", check=False)
    assert proc.returncode == 2 and "unknown dataset 'tyo'; did you mean 'toy'?" in proc.stderr
    proc = toy.c2dex("run", "--seq", "s99", check=False)
    assert proc.returncode == 2 and "unknown sequence(s) s99" in proc.stderr


def test_undeclared_parameter_read_fails_the_task(toy):
    toy.edit("tasks/toy.py", 'ctx.params["summary.precision"]', 'ctx.params["load.repeat"]')
    proc = toy.c2dex("run", check=False)
    assert proc.returncode == 1
    assert "task 'summary' does not declare parameter 'load.repeat'" in proc.stdout


def test_a_set_that_a_variant_shadows_is_warned(toy, caplog):
    """A variant's own keys win over --set: the variant keeps its value, and the run says so."""
    p = load_pipeline(toy.root / "pipeline.yaml", ["combine.offset=7.0"])
    with caplog.at_level("WARNING", logger="c2dex_flow.flow.config"):
        assert p.variant_params("shifted")["combine"]["offset"] == 5.0
    assert "variant 'shifted' sets combine.offset itself: --set does not change it there" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="c2dex_flow.flow.config"):
        assert p.variant_params("base")["combine"]["offset"] == 7.0
    assert not caplog.text

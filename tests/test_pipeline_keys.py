"""What the real pipeline.yaml's keys cover and what its targets plan, computed without running
a task: the dex-retargeting baselines' keys omit the C2Dex solve's settings (`params_when:`), and
a sequence report never plans the residual RL (`if_computed:`)."""

from __future__ import annotations

from conftest import c2dex_project

from c2dex_flow.flow.config import load_pipeline
from c2dex_flow.flow.planner import Node, Session


def _real_pipeline(tmp_path):
    """The real pipeline.yaml over a folder that lists one sequence (planning reads no files)."""
    data = tmp_path / "data"
    (data / "seq_0000" / "gt").mkdir(parents=True)
    (data / "seq_0000" / "gt" / "meta.json").write_text("{}")
    return c2dex_project(tmp_path / "p", data)


class _AnyDigest(dict):
    """Upstream digests for a key computed without running anything (all equal)."""

    def __missing__(self, node: Node) -> str:
        return "0" * 40


def test_baseline_retarget_keys_do_not_cover_the_c2dex_solve(tmp_path):
    """Changing `retarget.solve.*` changes the C2Dex variants' `retarget_solve` key (and its
    Table III twin's), not the baselines'."""
    project = _real_pipeline(tmp_path)

    def keys(*overrides: str) -> dict[tuple[str, str], str]:
        session = Session(load_pipeline(project.root / "pipeline.yaml", overrides))
        return {(task, v): session.key_parts(Node(task, "synth", "seq_0000", v), _AnyDigest()).key
                for task in ("retarget_solve", "gt_retarget_solve")
                for v in ("full", "wo_lap", "anyteleop", "dexpilot", "geort", "kp_vector")}

    c2dex_variants = {(t, v) for t in ("retarget_solve", "gt_retarget_solve") for v in ("full", "wo_lap")}

    base = keys()
    for change in ("retarget.solve.iterations=7", "retarget.solve.lambda_lap=1.0"):
        changed = {k for k, v in keys(change).items() if v != base[k]}
        assert changed == c2dex_variants
    session = Session(load_pipeline(project.root / "pipeline.yaml"))
    spec = session.pipeline.tasks["retarget_solve"]
    read = {v: session.param_values(spec, Node("retarget_solve", "synth", "seq_0000", v))
            for v in ("full", "dexpilot")}
    assert "retarget.solve" in read["full"] and "retarget.solve" not in read["dexpilot"]


def test_the_report_plans_no_rl_and_reads_it_if_computed(tmp_path):
    """The real pipeline.yaml: a report's plan has the replay, never the refinement, which it
    reads where computed."""
    session = Session(load_pipeline(_real_pipeline(tmp_path).root / "pipeline.yaml"))
    nodes = session.nodes(["report"], "synth", None, ["full"])
    tasks = {n.task for n in nodes}
    assert "replay" in tasks and "report" in tasks and "rl_refine" not in tasks
    report = next(n for n in nodes if n.task == "report")
    assert session.weak_upstream(report) == {t: Node(t, "synth", "seq_0000", "full")
                                             for t in ("rl_refine", "arm_ik", "arm_replay")}

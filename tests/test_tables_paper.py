"""Tables I, II and IV (`tasks/tables.py`) through the real engine on a tiny fixture whose
per-sequence results have known values: means, counts in the paper's style, captions, the LaTeX
`tabular` structure, and each table spanning its own variants whatever the run's."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest
from conftest import ToyProject, fixture_project

ROOT = Path(__file__).resolve().parents[1]

KNOWN = '''
import numpy as np

RANK = {"full": 0, "kp_vector": 1, "kp_dexpilot": 2, "wo_cc": 3, "wo_lap": 4, "wo_cpl": 5}


def known_rl(ctx):
    """Sequence i of variant v (rank r): relaxed success when i >= r, strict when i >= r + 1;
    ATE-pos 0.01 (r + 1) + 0.001 i, ATE-rot 0.1 r (an invalid execution, NaN, for r = 5, i = 0)."""
    i = int(ctx.source.files["value"].read_text())
    r = RANK[ctx.params["tag"]]
    bad = r == 5 and i == 0
    ctx.out.write_table("metrics", {
        "stage": ["rl"], "method": ["x"], "generator": ["fixture-v2"],
        "ate_pos_m": np.array([np.nan if bad else 0.01 * (r + 1) + 0.001 * i]),
        "ate_rot_rad": np.array([np.nan if bad else 0.1 * r]),
        "success_relaxed": np.array([float(i >= r and not bad)]),
        "success_strict": np.array([float(i >= r + 1 and not bad)])})


COLUMNS = ["sd_cm", "pmpjpe_mm", "mpjpe_mm", "cd_cm2", "f5_pct", "contact_f1"]


def known_init_eval(ctx):
    """init: every column 10 + i; the truth row is never a table row."""
    i = int(ctx.source.files["value"].read_text())
    return {"table": {"stage": ["init", "truth"],
                      **{c: np.array([10.0 + i, 0.0]) for c in COLUMNS}}}


def known_hoi_eval(ctx):
    """solved: every column 1 + i (w/o CC: 2 + i), contact F1 NaN for w/o CC on s01."""
    i = int(ctx.source.files["value"].read_text())
    wo = ctx.params["tag"] == "wo_cc"
    row = {c: np.array([(2.0 if wo else 1.0) + i]) for c in COLUMNS}
    if wo and i == 1:
        row["contact_f1"] = np.array([np.nan])
    return {"table": {"stage": ["solved"], "generator": ["fixture-v2"], **row}}
'''

BUDGET = ["tables.profile", "hoi.iterations", "retarget.solve.iterations", "sim.ppo.iterations",
          "sim.env.num_envs"]


def _export(stem: str) -> dict:
    return {f"{stem}.{x}": f"results/{{dataset}}/{stem}.{x}" for x in ("csv", "md", "tex")}


def _pipeline() -> dict:
    names = ["full", "kp_vector", "kp_dexpilot", "wo_cc", "wo_lap", "wo_cpl"]
    return {
        "paths": {"tasks": "tasks", "datasets": "datasets", "cache": "cache", "results": "results"},
        "datasets": {"fixture": {"adapter": "toy", "root": "data"}},
        "params": {"tag": "full", "tables": {"profile": "quick"}, "hoi": {"iterations": 7},
                   "retarget": {"solve": {"iterations": 9}}, "sim": {"ppo": {"iterations": 3},
                                                                     "env": {"num_envs": 2}}},
        "variants": {n: {"tag": n} for n in names},
        "tasks": {
            "rl_refine": {"fn": "tasks/known.py:known_rl", "inputs": ["source"], "params": ["tag"]},
            "init_eval": {"fn": "tasks/known.py:known_init_eval", "inputs": ["source"]},
            "hoi_eval": {"fn": "tasks/known.py:known_hoi_eval", "inputs": ["source"], "params": ["tag"]},
            "table_e2e": {"fn": "tasks/tables.py:table_e2e", "scope": "report",
                          "variants": ["full", "kp_vector", "kp_dexpilot"], "inputs": ["rl_refine"],
                          "params": BUDGET, "export": _export("table_e2e")},
            "table_ablation": {"fn": "tasks/tables.py:table_ablation", "scope": "report",
                               "variants": ["wo_cc", "wo_lap", "wo_cpl", "full"], "inputs": ["rl_refine"],
                               "params": BUDGET, "export": _export("table_ablation")},
            "table_hoi": {"fn": "tasks/tables.py:table_hoi", "scope": "report", "variants": ["full", "wo_cc"],
                          "inputs": ["init_eval", "hoi_eval"], "params": BUDGET,
                          "export": _export("table_hoi")},
        },
        "targets": {"tables": ["table_e2e", "table_hoi", "table_ablation"]},
        "defaults": {"dataset": "fixture", "variants": ["full"]},
    }


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> ToyProject:
    run = fixture_project(tmp_path_factory.mktemp("tables"), ["tables.py", "provenance.py"], KNOWN,
                          _pipeline())
    out = run.c2dex("run", "tables", "-j", "1")
    assert " 0 failed" in out.stdout
    return run


def _rows(path: Path) -> dict[str, dict]:
    return {r["method"]: r for r in csv.DictReader(path.open())}


def test_e2e_table_fractions_means_and_paper_counts(project):
    out = project.root / "results" / "fixture"
    text = (out / "table_e2e.csv").read_text().splitlines()
    assert text[0] == "method,n_seq,success_relaxed,success_strict,ate_pos_m,ate_rot_rad"
    rows = _rows(out / "table_e2e.csv")
    assert list(rows) == ["c2dex", "kp_vector", "kp_dexpilot"]
    for name, r in zip(rows, range(3), strict=True):
        row = rows[name]
        assert row["n_seq"] == "3"
        assert float(row["success_relaxed"]) == pytest.approx((3 - r) / 3, abs=1e-4)
        assert float(row["success_strict"]) == pytest.approx(max(2 - r, 0) / 3, abs=1e-4)
        assert float(row["ate_pos_m"]) == pytest.approx(0.01 * (r + 1) + 0.001)
        assert float(row["ate_rot_rad"]) == pytest.approx(0.1 * r)
    md = (out / "table_e2e.md").read_text()
    assert "| c2dex | 3 | 3/3 | 2/3 | 0.011 | 0.000 |" in md
    assert "| kp_dexpilot | 3 | 1/3 | 0/3 | 0.031 | 0.200 |" in md
    assert "dataset 'fixture' (3 sequences, generator fixture-v2; quick profile: HOI 7 iterations" in md
    assert "PPO 3 iterations × 2 envs" in md


def test_ablation_counts_an_invalid_execution_as_a_failure(project):
    rows = _rows(project.root / "results" / "fixture" / "table_ablation.csv")
    assert list(rows) == ["wo_cc", "wo_lap", "wo_cpl", "full"]
    # wo_cpl (rank 5): s00 invalid, no s01/s02 success (i < 5): 0/3; ATEs over the 2 valid runs
    assert float(rows["wo_cpl"]["success_relaxed"]) == 0.0
    assert float(rows["wo_cpl"]["ate_pos_m"]) == pytest.approx(0.06 + 0.0015)
    assert float(rows["full"]["success_relaxed"]) == pytest.approx(1.0)
    md = (project.root / "results" / "fixture" / "table_ablation.md").read_text()
    assert "| wo_cpl | 3 | 0/3 | 0/3 |" in md


def test_hoi_table_rows_from_init_and_variants(project):
    rows = _rows(project.root / "results" / "fixture" / "table_hoi.csv")
    assert list(rows) == ["init", "wo_cc", "c2dex"]
    assert float(rows["init"]["sd_cm"]) == pytest.approx(11.0)   # one init row per sequence
    assert float(rows["c2dex"]["pmpjpe_mm"]) == pytest.approx(2.0)
    assert float(rows["wo_cc"]["contact_f1"]) == pytest.approx(3.0)  # NaN-free mean of 2 and 4


def test_latex_is_a_tabular_fragment(project):
    for stem, ncol in (("table_e2e", 6), ("table_ablation", 6), ("table_hoi", 8)):
        tex = (project.root / "results" / "fixture" / f"{stem}.tex").read_text().splitlines()
        assert tex[0].startswith("% ") and tex[1] == r"\begin{tabular}{l" + "r" * (ncol - 1) + "}"
        assert tex[-1] == r"\end{tabular}" and tex.count(r"\hline") == 3
        body = [line for line in tex if line.endswith(r"\\")]
        assert all(line.count("&") == ncol - 1 for line in body)
        assert not any(re.search(r"(?<!\\)[%_#]", line) for line in body[1:])  # escaped names


def test_tables_span_their_own_variants(project):
    out = project.c2dex("run", "tables", "--variant", "wo_lap", "-j", "1").stdout  # irrelevant variant
    assert ": 0 computed" in out

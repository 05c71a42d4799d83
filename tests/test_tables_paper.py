"""Tables I, II and IV (`tasks/tables.py`) through the real engine on a tiny fixture whose
per-sequence results have known values: means, counts in the paper's style, captions, the LaTeX
`tabular` structure, and each table spanning its own variants whatever the run's."""

from __future__ import annotations

import csv
import json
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
    ATE-pos 0.01 (r + 1) + 0.001 i, ATE-rot 0.1 r (an invalid execution, NaN, for r = 5, i = 0);
    1000 (i + 1) refinement frames, sequence 0 stopped early."""
    i = int(ctx.source.files["value"].read_text())
    r = RANK[ctx.params["tag"]]
    ctx.out.info.update({"env_steps": 1000 * (i + 1), "stopped": "tracks" if i == 0 else "budget"})
    bad = r == 5 and i == 0
    ctx.out.write_table("metrics", {
        "stage": ["rl"], "method": ["x"], "generator": ["fixture-v2"],
        "ate_pos_m": np.array([np.nan if bad else 0.01 * (r + 1) + 0.001 * i]),
        "ate_rot_rad": np.array([np.nan if bad else 0.1 * r]),
        "success_relaxed": np.array([float(i >= r and not bad)]),
        "success_strict": np.array([float(i >= r + 1 and not bad)]),
        "lifted": np.array([np.nan if i == 2 else float(i == 0)]),   # s02: the truth does not lift
        "carried_pct": np.array([10.0 * (r + 1)])})


def known_oracle(ctx):
    """The oracle of sequence i: lifted, carried 90 %, ATE-pos 0.005; tagged with its variant."""
    return {"metrics": {"stage": ["rl"], "method": ["oracle"], "tag": [ctx.params["tag"]],
                        "ate_pos_m": np.array([0.005]), "ate_rot_rad": np.array([0.05]),
                        "success_relaxed": np.array([1.0]), "success_strict": np.array([1.0]),
                        "lifted": np.array([1.0]), "carried_pct": np.array([90.0])}}


def known_calibration(ctx):
    """Static rows (never lifted, carried 0 %, ATE-pos 0.2: fails) and the oracle's, per sequence;
    `tags` records the variants the oracle ran under."""
    seqs = sorted(label.split("/", 1)[1] for label in ctx.input("oracle_rl_refine"))
    tags = sorted({str(a.table("metrics")["tag"][0]) for a in ctx.input("oracle_rl_refine").values()})
    n = len(seqs)
    ctx.out.info["tags"] = tags
    ctx.out.write_table("calibration", {
        "seq": seqs * 2, "method": ["static"] * n + ["oracle"] * n, "stage": ["rl"] * (2 * n),
        "ate_pos_m": np.array([0.2] * n + [0.005] * n), "ate_rot_rad": np.array([0.3] * n + [0.05] * n),
        "success_relaxed": np.array([0.0] * n + [1.0] * n), "success_strict": np.array([0.0] * n + [1.0] * n),
        "lifted": np.array([0.0] * n + [1.0] * n), "carried_pct": np.array([0.0] * n + [90.0] * n)})


COLUMNS = ["sd_cm", "pmpjpe_mm", "mpjpe_mm", "cd_cm2", "f5_pct", "contact_f1"]


def known_init_eval(ctx):
    """init: every column 10 + i; truth (the floor row): 0.5 + i."""
    i = int(ctx.source.files["value"].read_text())
    return {"table": {"stage": ["init", "truth"],
                      **{c: np.array([10.0 + i, 0.5 + i]) for c in COLUMNS}}}


def known_hoi_eval(ctx):
    """solved: every column 1 + i (w/o CC: 2 + i), contact F1 NaN for w/o CC on s01."""
    i = int(ctx.source.files["value"].read_text())
    wo = ctx.params["tag"] == "wo_cc"
    row = {c: np.array([(2.0 if wo else 1.0) + i]) for c in COLUMNS}
    if wo and i == 1:
        row["contact_f1"] = np.array([np.nan])
    return {"table": {"stage": ["solved"], "generator": ["fixture-v2"], **row}}
'''

BUDGET = ["hoi.iterations", "retarget.solve.iterations", "sim.ppo.iterations",
          "sim.env.num_envs", "sim.refine", "sim.cem"]


CEM = {"samples": 5, "iterations": 2, "horizon": 6, "commit": 3, "feedback": True}


def _export(stem: str) -> dict:
    return {f"{stem}.{x}": f"results/{{dataset}}/{stem}.{x}" for x in ("csv", "md", "tex")}


def _pipeline() -> dict:
    names = ["full", "kp_vector", "kp_dexpilot", "wo_cc", "wo_lap", "wo_cpl"]
    return {
        "paths": {"tasks": "tasks", "datasets": "datasets", "cache": "cache", "results": "results"},
        "datasets": {"fixture": {"adapter": "toy", "root": "data"}},
        "params": {"tag": "full", "hoi": {"iterations": 7},
                   "retarget": {"solve": {"iterations": 9}}, "sim": {"ppo": {"iterations": 3},
                                                                     "env": {"num_envs": 2},
                                                                     "refine": "ppo", "cem": CEM}},
        "variants": {n: {"tag": n} for n in names},
        "tasks": {
            "rl_refine": {"fn": "tasks/known.py:known_rl", "inputs": ["source"], "params": ["tag"]},
            "oracle_rl_refine": {"fn": "tasks/known.py:known_oracle", "inputs": ["source"],
                                 "params": ["tag"]},
            "calibration": {"fn": "tasks/known.py:known_calibration", "scope": "report", "variants": ["full"],
                            "inputs": ["oracle_rl_refine"]},
            "init_eval": {"fn": "tasks/known.py:known_init_eval", "inputs": ["source"]},
            "hoi_eval": {"fn": "tasks/known.py:known_hoi_eval", "inputs": ["source"], "params": ["tag"]},
            "table_e2e": {"fn": "tasks/tables.py:table_e2e", "scope": "report",
                          "variants": ["full", "kp_vector", "kp_dexpilot"],
                          "inputs": ["rl_refine", "calibration"],
                          "params": BUDGET, "export": _export("table_e2e")},
            "table_ablation": {"fn": "tasks/tables.py:table_ablation", "scope": "report",
                               "variants": ["wo_cc", "wo_lap", "wo_cpl", "full"],
                               "inputs": ["rl_refine", "calibration"],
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
    assert text[0] == "method,n_seq,success_relaxed,success_strict,lifted,carried_pct,ate_pos_m,ate_rot_rad"
    rows = _rows(out / "table_e2e.csv")
    assert list(rows) == ["c2dex", "kp_vector", "kp_dexpilot", "static", "oracle"]
    for name, r in zip(list(rows)[:3], range(3), strict=True):
        row = rows[name]
        assert row["n_seq"] == "3"
        assert float(row["success_relaxed"]) == pytest.approx((3 - r) / 3, abs=1e-4)
        assert float(row["success_strict"]) == pytest.approx(max(2 - r, 0) / 3, abs=1e-4)
        assert float(row["ate_pos_m"]) == pytest.approx(0.01 * (r + 1) + 0.001)
        assert float(row["ate_rot_rad"]) == pytest.approx(0.1 * r)
        assert float(row["lifted"]) == pytest.approx(0.5)   # NaN-free: 1 of 2
        assert float(row["carried_pct"]) == pytest.approx(10.0 * (r + 1))
    assert float(rows["static"]["success_relaxed"]) == 0.0 and float(rows["static"]["lifted"]) == 0.0
    assert float(rows["oracle"]["carried_pct"]) == pytest.approx(90.0)
    md = (out / "table_e2e.md").read_text()
    assert "| c2dex | 3 | 3/3 | 2/3 | 1/2 | 10.000 | 0.011 | 0.000 |" in md   # lifted of 2 that lift
    assert "| kp_dexpilot | 3 | 1/3 | 0/3 | 1/2 | 30.000 | 0.031 | 0.200 |" in md
    assert "| static | 3 | 0/3 | 0/3 | 0/3 | 0.000 | 0.200 | 0.300 |" in md
    assert "| oracle | 3 | 3/3 | 3/3 | 3/3 | 90.000 | 0.005 | 0.050 |" in md
    assert "static = the object never moved" in md
    assert "dataset 'fixture' (3 sequences, generator fixture-v2; budget: HOI 7 iterations" in md
    assert "profile" not in md                                 # the numbers, not a label that could lie
    assert "PPO 3 iterations × 2 envs" in md
    assert ("Budget actually used: refinement used a median 2,000 env frames per sequence (max 3,000); "
            "3 of 9 stopped early") in md


def test_ablation_counts_an_invalid_execution_as_a_failure(project):
    rows = _rows(project.root / "results" / "fixture" / "table_ablation.csv")
    assert list(rows) == ["wo_cc", "wo_lap", "wo_cpl", "full", "static", "oracle"]
    # wo_cpl (rank 5): s00 invalid, no s01/s02 success (i < 5): 0/3; ATEs over the 2 valid runs
    assert float(rows["wo_cpl"]["success_relaxed"]) == 0.0
    assert float(rows["wo_cpl"]["ate_pos_m"]) == pytest.approx(0.06 + 0.0015)
    assert float(rows["full"]["success_relaxed"]) == pytest.approx(1.0)
    md = (project.root / "results" / "fixture" / "table_ablation.md").read_text()
    assert "| wo_cpl | 3 | 0/3 | 0/3 |" in md


def test_calibration_runs_under_its_own_variant_only(project):
    """Tables I and IV span six variants between them; the oracle ran under `full` alone."""
    manifests = [json.loads(m.read_text()) for m in (project.root / "cache").rglob("manifest.json")]
    oracle = [m for m in manifests if m.get("task") == "oracle_rl_refine"]
    assert sorted(m["seq"] for m in oracle) == ["s00", "s01", "s02"]   # not one per variant
    assert {m["variant"] for m in oracle} == {"full"}
    assert [m["info"]["tags"] for m in manifests if m.get("task") == "calibration"] == [["full"]]


def test_hoi_table_rows_from_init_and_variants(project):
    rows = _rows(project.root / "results" / "fixture" / "table_hoi.csv")
    assert list(rows) == ["init", "wo_cc", "c2dex", "truth"]
    assert float(rows["init"]["sd_cm"]) == pytest.approx(11.0)   # one init row per sequence
    assert float(rows["truth"]["sd_cm"]) == pytest.approx(1.5)   # the floor row, once per sequence
    assert float(rows["c2dex"]["pmpjpe_mm"]) == pytest.approx(2.0)
    assert float(rows["wo_cc"]["contact_f1"]) == pytest.approx(3.0)  # NaN-free mean of 2 and 4


def test_latex_is_a_tabular_fragment(project):
    for stem, ncol in (("table_e2e", 8), ("table_ablation", 8), ("table_hoi", 8)):
        tex = (project.root / "results" / "fixture" / f"{stem}.tex").read_text().splitlines()
        assert tex[0].startswith("% ") and tex[1] == r"\begin{tabular}{l" + "r" * (ncol - 1) + "}"
        assert tex[-1] == r"\end{tabular}" and tex.count(r"\hline") == 3
        body = [line for line in tex if line.endswith(r"\\")]
        assert all(line.count("&") == ncol - 1 for line in body)
        assert not any(re.search(r"(?<!\\)[%_#]", line) for line in body[1:])  # escaped names


def test_tables_span_their_own_variants(project):
    out = project.c2dex("run", "tables", "--variant", "wo_lap", "-j", "1").stdout  # irrelevant variant
    assert ": 0 computed" in out

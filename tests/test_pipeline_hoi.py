"""The real C2Dex pipeline.yaml end to end on one small SynthHOI sequence (short solve)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml
from conftest import ToyProject

from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pipeline")
    generate_sequence(tmp / "synth", 0, SynthConfig(n=1, seed=5, min_frames=45, max_frames=50,
                                                    objects=("005_tomato_soup_can",)))
    pipeline = yaml.safe_load((ROOT / "pipeline.yaml").read_text())
    pipeline["paths"] = {"tasks": str(ROOT / "tasks"), "datasets": str(ROOT / "datasets"),
                         "cache": "cache", "results": "results"}
    pipeline["datasets"] = {"synth": {"adapter": "synthetic", "root": str(tmp / "synth")}}
    for task in pipeline["tasks"].values():
        file, func = task["fn"].split(":")
        task["fn"] = f"{ROOT / file}:{func}"
    (tmp / "pipeline.yaml").write_text(yaml.safe_dump(pipeline, sort_keys=False))
    return ToyProject(tmp)


def test_hoi_metrics_and_figure_for_both_variants(project):
    run = project.c2dex("run", "hoi-metrics", "figures", "--variant", "full", "--variant", "wo_cc",
                        "-j", "2", "--set", "hoi.iterations=40")
    assert " 0 failed, 0 skipped" in run.stdout
    rows = list(csv.DictReader((project.root / "results/synth/hoi_metrics.csv").open()))
    assert {(r["variant"], r["stage"]) for r in rows} == {("full", "init"), ("full", "solved"),
                                                          ("wo_cc", "init"), ("wo_cc", "solved")}
    by = {(r["variant"], r["stage"]): r for r in rows}
    for r in rows:
        assert r["seq"] == "seq_0000"
        assert float(r["mpjpe_mm"]) > 0 and float(r["pmpjpe_mm"]) > 0
    # even a short solve reduces the penetration of the noisy initial hand
    assert float(by[("full", "solved")]["pen_max_mm"]) < float(by[("full", "init")]["pen_max_mm"])
    assert (project.root / "results/synth/figures/seq_0000_full_hoi.png").stat().st_size > 10_000
    # the w/o CC variant shares everything upstream of stable_contacts
    statuses = project.status("hoi-metrics", "--variant", "full", "--variant", "wo_cc")
    keys = {}
    for s in statuses:
        keys.setdefault(s["task"], set()).add(s["key"])
    assert len(keys["contact_obs"]) == 1 and len(keys["segments"]) == 1
    assert len(keys["stable_contacts"]) == 2 and len(keys["hoi_solve"]) == 2
    again = project.c2dex("run", "hoi-metrics", "figures", "--variant", "full", "--variant", "wo_cc",
                          "--set", "hoi.iterations=40")
    assert " 0 computed" in again.stdout

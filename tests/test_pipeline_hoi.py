"""The real C2Dex pipeline.yaml end to end on one small SynthHOI sequence (short solve)."""

from __future__ import annotations

import csv
import json

import pytest
from conftest import c2dex_project

from c2dex_flow.flow.tables import read_table
from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pipeline")
    generate_sequence(tmp / "synth", 0, SynthConfig(n=2, seed=5, min_frames=45, max_frames=50,
                                                    objects=("005_tomato_soup_can",)))
    # a sequence in which the hand never touches the object
    generate_sequence(tmp / "synth", 1, SynthConfig(n=2, seed=5, min_frames=40, max_frames=40,
                                                    objects=("005_tomato_soup_can",), no_contact=True))
    return c2dex_project(tmp, tmp / "synth")


def test_hoi_metrics_and_figure_for_both_variants(project):
    run = project.c2dex("run", "hoi-metrics", "figures", "--variant", "full", "--variant", "wo_cc",
                        "-j", "2", "--set", "hoi.iterations=60")
    assert " 0 failed, 0 skipped" in run.stdout
    rows = list(csv.DictReader((project.root / "results/synth/hoi_metrics.csv").open()))
    no_contact = [r for r in rows if r["seq"] == "seq_0001"]
    rows = [r for r in rows if r["seq"] == "seq_0000"]
    by = {(r["variant"], r["stage"]): {k: (float(v) if k not in ("seq", "variant", "stage") else v)
                                       for k, v in r.items()} for r in rows}
    assert set(by) == {(v, s) for v in ("full", "wo_cc") for s in ("truth", "init", "solved")}
    assert all(r["seq"] == "seq_0000" for r in rows)
    # the ground-truth hand scored against itself: the floor
    truth = by[("full", "truth")]
    assert truth["contact_f1"] == 1.0 and truth["mpjpe_mm"] == 0.0 and truth["jitter_mm"] < 1.0
    assert 0 <= truth["sd_cm"] < 11 and truth["f5_pct"] > 90
    init, full, wo_cc = by[("full", "init")], by[("full", "solved")], by[("wo_cc", "solved")]
    assert init["mpjpe_mm"] > 5 and init["pmpjpe_mm"] > 1
    # the full variant found stable contacts and the solve moved the contact metrics
    assert full["n_stable_contacts"] > 0 and wo_cc["n_stable_contacts"] == 0
    assert full["target_err_mm"] > 0 and full["obs_recall"] > 0
    assert full["contact_f1"] != init["contact_f1"] and full["pen_max_mm"] != init["pen_max_mm"]
    assert (project.root / "results/synth/figures/seq_0000_full_hoi.png").stat().st_size > 10_000
    # w/o CC shares everything upstream of stable_contacts, and the initial-estimate evaluation
    statuses = project.status("hoi-metrics", "--variant", "full", "--variant", "wo_cc")
    keys = {}
    for s in statuses:
        if s.get("seq") == "seq_0000":
            keys.setdefault(s["task"], set()).add(s["key"])
    assert len(keys["contact_obs"]) == 1 and len(keys["segments"]) == 1 and len(keys["init_eval"]) == 1
    assert len(keys["truth"]) == 1       # the ground truth as the evaluations read it: built once
    assert len(list((project.root / "cache/objects/truth").glob("*/*"))) == 2   # one per sequence
    assert len(keys["stable_contacts"]) == 2 and len(keys["hoi_solve"]) == 2
    # no hand–object contact at all: runs through, with empty contacts and nothing to hold
    assert {(r["variant"], r["stage"]) for r in no_contact} == set(by)
    for r in no_contact:
        assert r["n_stable_contacts"] in ("0.0000", "nan") and r["sd_cm"] == "nan"
        assert float(r["contact_recall"]) == 1.0  # the truth has no contact to find
    again = project.c2dex("run", "hoi-metrics", "figures", "--variant", "full", "--variant", "wo_cc",
                          "--set", "hoi.iterations=60")
    assert " 0 computed" in again.stdout


def test_the_depth_split_coarsens_the_papers_segments(project):
    """The default segment test (split along the camera ray, segments.eps_depth) links every pair of
    frames the paper's (`paper_segments`) links, and on this sequence, whose hand and object depth
    errors drift apart, more."""
    project.c2dex("run", "segments", "--variant", "full", "--variant", "paper_segments", "-s", "seq_0000")
    segs = {}
    for variant in ("full", "paper_segments"):
        [status] = [s for s in project.status("segments", "--variant", variant, "-s", "seq_0000")
                    if s["task"] == "segments"]
        key = status["key"]
        rows = read_table(project.root / "cache/objects/segments" / key[:2] / key / "table.parquet")
        segs[variant] = list(zip(rows["start"].tolist(), rows["end"].tolist(), strict=True))
    assert len(segs["full"]) < len(segs["paper_segments"])
    starts = {a for a, _ in segs["paper_segments"]}
    assert all(a in starts for a, _ in segs["full"])  # a coarsening: its boundaries are the paper's


def test_contact_causes_through_the_engine(project):
    """`contact-causes`: one row per swap and sequence, each swap's own observations, the table's means."""
    run = project.c2dex("run", "contact-causes", "-j", "2")
    assert " 0 failed, 0 skipped" in run.stdout
    rows = list(csv.DictReader((project.root / "results/synth/contact_causes.csv").open()))
    swaps = ("estimate", "true_depth", "true_object", "true_hand", "true_segments", "truth")
    assert sorted((r["seq"], r["swap"]) for r in rows) == sorted((s, w) for s in ("seq_0000", "seq_0001")
                                                                   for w in swaps)
    touched = {r["swap"]: r for r in rows if r["seq"] == "seq_0000"}
    assert float(touched["estimate"]["observations"]) > 0
    assert float(touched["truth"]["wrong_removed"]) > 0                     # the truth removes wrong ones
    assert touched["true_segments"]["obs_precision"] == touched["estimate"]["obs_precision"]
    # the sequence without contact: nothing true to find, no stable contact from the truth
    untouched = {r["swap"]: r for r in rows if r["seq"] == "seq_0001"}
    assert float(untouched["truth"]["n_stable_contacts"]) == 0.0
    table = (project.root / "results/synth/contact_causes.md").read_text()
    assert "| truth | 2 |" in table and "wrong_3_10mm" in table


def test_refine_object_variant_moves_the_object(project):
    """`refine_obj` (hoi.refine_object): the solve writes moved object poses, its evaluation scores
    them (the posed Chamfer and the object-relative MPJPE change), the paper's `full` keeps the
    imported poses (its Chamfer is init's)."""
    run = project.c2dex("run", "hoi-metrics", "--variant", "full", "--variant", "refine_obj",
                        "-j", "2", "--set", "hoi.iterations=60")
    assert " 0 failed, 0 skipped" in run.stdout
    shifts = {}
    for manifest in (project.root / "cache/objects/hoi_solve").glob("*/*/manifest.json"):
        m = json.loads(manifest.read_text())
        if m["seq"] == "seq_0000":
            shifts[m["variant"]] = m["info"].get("object_shift_mm_mean")
    assert shifts["full"] is None and shifts["refine_obj"] > 0.01
    rows = [r for r in csv.DictReader((project.root / "results/synth/hoi_metrics.csv").open())
            if r["seq"] == "seq_0000"]
    by = {(r["variant"], r["stage"]): r for r in rows}
    init, full, moved = by[("full", "init")], by[("full", "solved")], by[("refine_obj", "solved")]
    assert full["cd_cm2"] == init["cd_cm2"] and moved["cd_cm2"] != init["cd_cm2"]
    assert float(by[("full", "truth")]["obj_mpjpe_mm"]) == 0.0
    assert float(by[("full", "truth")]["obj_depth_mm"]) == 0.0
    assert 0 < float(init["obj_depth_mm"]) <= float(init["obj_mpjpe_mm"])   # a part of the relative error
    # the object's own depth error: 0 for the truth, the tracker's for init, moved by refine_obj
    assert float(by[("full", "truth")]["obj_t_depth_mm"]) == 0.0
    assert float(init["obj_t_depth_mm"]) > 0 and full["obj_t_depth_mm"] == init["obj_t_depth_mm"]
    assert moved["obj_t_depth_mm"] != init["obj_t_depth_mm"]
    assert float(moved["obj_mpjpe_mm"]) > 0 and moved["obj_mpjpe_mm"] != full["obj_mpjpe_mm"]

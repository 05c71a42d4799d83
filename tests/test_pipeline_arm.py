"""The real pipeline.yaml's arm block end to end on one small SynthHOI sequence (issue 25):
`c2dex run arm-eval` places and solves the arm, executes it in MuJoCo with the replay's finger
targets and writes arm_success.csv with the issue's columns; the report then draws the arm's
tracking plot and the arm in the recording."""

from __future__ import annotations

import csv
import json

import pytest
from conftest import c2dex_project
from test_pipeline_sim import UPSTREAM

from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence

COLUMNS = ["seq", "method", "executable", "pos_err_max_mm", "rot_err_max_deg", "lifted", "success_relaxed",
           "success_strict", "replay_lifted", "replay_success_relaxed", "replay_success_strict"]


@pytest.mark.slow
def test_arm_eval_writes_the_arm_success_table(tmp_path):
    generate_sequence(tmp_path / "synth", 0, SynthConfig(n=1, seed=5, min_frames=30, max_frames=32,
                                                         objects=("005_tomato_soup_can",)))
    project = c2dex_project(tmp_path, tmp_path / "synth")
    run = project.c2dex("run", "arm-eval", "-j", "2", *UPSTREAM, timeout=900)
    assert " 0 failed, 0 skipped" in run.stdout
    with (tmp_path / "results/synth/arm_success.csv").open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        assert reader.fieldnames == COLUMNS
    assert [(r["seq"], r["method"]) for r in rows] == [("seq_0000", "c2dex")]
    row = rows[0]
    assert row["executable"] in ("0", "1") and float(row["pos_err_max_mm"]) >= 0.0
    for k in COLUMNS[5:]:
        assert row[k] in ("0", "1", "")
    manifests = [json.loads(p.read_text()) for p in (tmp_path / "cache/objects").glob("*/*/*/manifest.json")]
    ik = next(m for m in manifests if m.get("task") == "arm_ik")["info"]
    sim = next(m for m in manifests if m.get("task") == "arm_replay")["info"]
    assert (row["executable"] == "1") == ik["executable"]
    assert sim["status"] == "complete" and sim["stage"] == "arm_replay"
    assert len(ik["world_to_robot"]) == 4 and ik["joint_names"][0] == "right_shoulder_pitch_joint"

    report = project.c2dex("report", "--seq", "seq_0000", "-j", "2", *UPSTREAM, timeout=900)
    assert " 0 failed, 0 skipped" in report.stdout
    folder = tmp_path / "results/synth/report/seq_0000_full"
    assert (folder / "arm_tracking.png").stat().st_size > 0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["arm.ik"] == "shown" and summary["arm.replay"] == "shown"
    from c2dex_flow.report.rrd import read_recording

    assert len(read_recording(folder / "scene.rrd")["/world/arm"]) == summary["frames"]

"""The real pipeline.yaml's execution block end to end on one small SynthHOI sequence:
`c2dex run rl-eval` replays and refines the C2Dex trajectory and writes rl_success.csv with
the issue's columns; a fixed seed reproduces the refined rollout's metrics."""

from __future__ import annotations

import csv
import shutil

import pytest
from conftest import c2dex_project

from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence

# short HOI and retargeting solves (every pipeline test on a generated sequence), then PPO's
UPSTREAM = ["--set", "hoi.iterations=20", "--set", "retarget.solve.iterations=30",
            "--set", "retarget.init.iterations=20", "--set", "retarget.init.coarse_iterations=20"]
SHORT = [*UPSTREAM, "--set", "sim.ppo.iterations=2", "--set", "sim.ppo.steps_per_env=8",
         "--set", "sim.env.num_envs=4", "--set", "sim.ppo.mini_batches=2", "--set", "sim.refine=ppo"]
COLUMNS = ["seq", "method", "stage", "ate_pos_m", "ate_rot_rad", "success_relaxed", "success_strict",
           "lifted", "carried_pct", "contact_frames", "peak_force_n", "pre_grasp_shift_cm"]


@pytest.mark.slow
def test_rl_eval_writes_the_success_table(tmp_path):
    generate_sequence(tmp_path / "synth", 0, SynthConfig(n=1, seed=5, min_frames=30, max_frames=32,
                                                         objects=("005_tomato_soup_can",)))
    project = c2dex_project(tmp_path, tmp_path / "synth")
    run = project.c2dex("run", "rl-eval", "-j", "2", *SHORT, timeout=900)
    assert " 0 failed, 0 skipped" in run.stdout
    table = tmp_path / "results/synth/rl_success.csv"
    with table.open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        assert reader.fieldnames == COLUMNS
    assert [(r["method"], r["stage"]) for r in rows] == [(m, s) for m in ("c2dex", "oracle", "static")
                                                         for s in ("replay", "rl")]
    for r in rows:
        assert r["success_relaxed"] in ("0", "1") and r["success_strict"] in ("0", "1")
        assert r["lifted"] in ("0", "1", "nan") and 0.0 <= float(r["carried_pct"]) <= 100.0
    static = [r for r in rows if r["method"] == "static"]
    assert static[0]["contact_frames"] == "0" and float(static[0]["peak_force_n"]) == 0.0
    assert {k: v for k, v in static[0].items() if k != "stage"} == {k: v for k, v in static[1].items()
                                                                     if k != "stage"}
    assert (tmp_path / "results/synth/figures").glob("*_rl_curve.png")
    first = table.read_text()
    for task in ("rl_refine", "rl_eval"):   # computed again from scratch: the same bytes
        shutil.rmtree(tmp_path / "cache" / "objects" / task)
    again = project.c2dex("run", "rl-eval", "-j", "1", *SHORT, timeout=900)
    assert "0 failed" in again.stdout and table.read_text() == first


@pytest.mark.slow
def test_rl_refine_plans_with_cem_in_the_perceived_object_scene(tmp_path):
    """`sim.refine: cem` through the real pipeline: the method plans in a scene of the perceived
    object (`object_convex` is computed for it), executes in the true one, and records its
    planner's curve, its passes and the frames it used against its budget; the oracle plans in
    the true scene."""
    import json

    generate_sequence(tmp_path / "synth", 0, SynthConfig(n=1, seed=5, min_frames=30, max_frames=32,
                                                         objects=("005_tomato_soup_can",)))
    project = c2dex_project(tmp_path, tmp_path / "synth")
    tiny = ["--set", "sim.refine=cem", "--set", "sim.cem.samples=4", "--set", "sim.cem.elites=2",
            "--set", "sim.cem.iterations=1", "--set", "sim.cem.horizon=4", "--set", "sim.cem.commit=2",
            "--set", "sim.cem.early_stop=false", "--set", "sim.cem.budget=1000"]   # ~360 frames a pass
    run = project.c2dex("run", "rl_refine", "oracle_rl_refine", "-j", "2", *UPSTREAM, *tiny, timeout=900)
    assert " 0 failed, 0 skipped" in run.stdout
    found = {}
    for manifest in (tmp_path / "cache" / "objects").glob("*/*/*/manifest.json"):
        m = json.loads(manifest.read_text())
        found[m.get("task")] = (manifest.parent, m.get("info", {}))
    assert "object_convex" in found
    for task in ("rl_refine", "oracle_rl_refine"):
        folder, info = found[task]
        assert info["refiner"] == "cem" and info["stage"] == "rl"
        assert len(info["curve"]) == 15 and info["env_steps"] > 15 * 4 * 4   # 29 frames, 2 per plan
        assert (folder / "residual.npy").is_file() and (folder / "curve.png").is_file()
        assert info["selected"] == "refined" and info["model_tracking_error_m"]["refined"] >= 0
        # the budget is honoured and counted: passes while another fits, then stop
        assert info["env_steps_budget"] == 1000 and info["env_steps"] <= 1000
        assert info["passes"] == len(info["pass_costs"]) >= 2 and info["stopped"] == "budget"


@pytest.mark.slow
def test_the_oracle_lifts_and_carries_a_generated_pick_and_carry(tmp_path):
    """The true HOI of a synthhoi-v3 pick-and-carry (a tennis ball lifted 15 cm, carried, placed:
    the v3 dev set's seq_0008, generated again from its seed and index) through the C2Dex
    retargeting and the pipeline's scene, grip and wrist tracking, open loop: the object is
    lifted and carried (docs/sim.md); the never-moved object is not."""
    import json

    generate_sequence(tmp_path / "synth", 8, SynthConfig(n=10, seed=111, difficulty="medium"))
    project = c2dex_project(tmp_path, tmp_path / "synth")
    run = project.c2dex("run", "oracle_replay", "static_exec", "-j", "2",
                        "--set", "retarget.solve.iterations=600", timeout=1200)
    assert " 0 failed, 0 skipped" in run.stdout
    info, folders = {}, {}
    for manifest in (tmp_path / "cache" / "objects").glob("*/*/*/manifest.json"):
        m = json.loads(manifest.read_text())
        if m.get("task") in ("oracle_replay", "static_exec"):
            info[m["task"]], folders[m["task"]] = m["info"], (manifest.parent, m)
    oracle = info["oracle_replay"]
    # what it commanded (`c2dex export --stage commanded`): pressed past the plan where it grips
    from c2dex_flow.flow.context import Artifact
    from c2dex_flow.io.executed import read_commands

    sent = read_commands(Artifact(*folders["oracle_replay"]))
    assert sent.gripping.sum() == oracle["grip_frames"] > 20
    assert oracle["opposition"] < 1.0                              # the pads push against each other
    assert max(abs(g) for g in oracle["onset_gap_mm"].values()) < 5.0   # on the true surface at the onset
    assert oracle["lifted"] == 1.0 and oracle["carried_pct"] > 80.0 and oracle["success_relaxed"] == 1.0
    assert oracle["peak_rise_m"] > 0.8 * oracle["true_peak_rise_m"]
    assert oracle["pre_grasp_shift_cm"] < 0.5                      # the approach did not knock it
    assert 0 < oracle["wrist_track_mm"] < 3.0 and 0 < oracle["wrist_track_deg"] < 3.0   # the wrist follows
    assert info["static_exec"]["success_relaxed"] == 0.0


@pytest.mark.slow
def test_the_open_hand_approach_does_not_knock_a_resting_bottle(tmp_path):
    """The v3 dev set's seq_0003 (a 0.6 kg mustard bottle; generated again from its seed and
    index): its retargeted plan reaches the grasp pose in the frame the contacts switch on, and
    the fingers that swing in first knock the bottle (docs/sim.md: 0.7 cm before the grasp). With
    the hand waiting open and closing at the onset (`sim.grip.approach_frames`), the bottle rests
    within 5 mm until the grasp (measured 0.11 cm)."""
    import json

    generate_sequence(tmp_path / "synth", 3, SynthConfig(n=10, seed=111, difficulty="medium"))
    project = c2dex_project(tmp_path, tmp_path / "synth")
    shift = {}
    for frames in (0, 5):
        run = project.c2dex("run", "oracle_replay", "-j", "2", "--set", "retarget.solve.iterations=600",
                            "--set", f"sim.grip.approach_frames={frames}", timeout=1200)
        assert " 0 failed, 0 skipped" in run.stdout
        for manifest in (tmp_path / "cache" / "objects" / "oracle_replay").glob("*/*/manifest.json"):
            m = json.loads(manifest.read_text())
            if m["parts"]["params"]["sim.grip"]["approach_frames"] == frames:
                shift[frames] = m["info"]["pre_grasp_shift_cm"]
    assert shift[5] < 0.5                                          # cm: an open hand reaches the grasp
    assert shift[0] > 2 * shift[5]                                 # the plan as it is knocks the bottle

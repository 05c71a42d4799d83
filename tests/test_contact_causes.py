"""Issue 23's cause breakdown (c2dex_flow/hoi/contact_causes.py) on a generated SynthHOI sequence:
each swap replaces what it names, feeding the truth removes wrong observations, the bins partition
the wrong ones, and an estimate that is the truth leaves nothing to remove."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, synth_folder
from test_adapter_video import load_adapter, source_view

from c2dex_flow.geometry.camera import camera_centres
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hoi.contact_causes import (
    SWAPS,
    ChainConfig,
    contact_causes,
    depth_corrected,
    posed,
)
from c2dex_flow.io.truth import Truth
from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.layout import SequencePaths, list_sequences, read_gt
from c2dex_flow.synth.truth import ground_truth_in_camera

pytestmark = pytest.mark.slow   # a generated sequence and six contact chains: minutes on 2 cores


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return synth_folder(tmp_path_factory, "causes", SynthConfig(n=1, seed=5, min_frames=40, max_frames=40,
                                                                objects=("005_tomato_soup_can",)))


@pytest.fixture(scope="module")
def sequence(root):
    seq = list_sequences(root)[0]
    adapter = load_adapter("synthetic")
    gt = read_gt(SequencePaths(root / seq))
    track = ground_truth_in_camera(gt)
    hand = load_human_hand("anny")
    truth = Truth.build(hand, track, [], np.asarray(gt["meta"]["held"], bool))
    return hand, adapter.load_perception(source_view(adapter, seq, {"root": str(root)})), track, truth


def test_depth_correction_moves_the_wrist_along_its_ray_to_the_true_distance(sequence):
    hand, estimate, track, _ = sequence
    est, true = posed(hand, estimate), posed(hand, track)
    centres = camera_centres(estimate.camera.world_to_cam, len(est.vertices))
    fixed = depth_corrected(est, true, centres)
    np.testing.assert_allclose(np.linalg.norm(fixed.wrist - centres, axis=1),
                               np.linalg.norm(true.wrist - centres, axis=1), atol=1e-9)
    ray = lambda w: (w - centres) / np.linalg.norm(w - centres, axis=1, keepdims=True)  # noqa: E731
    np.testing.assert_allclose(ray(fixed.wrist), ray(est.wrist), atol=1e-9)   # same image position
    offset = fixed.vertices - est.vertices                                      # a rigid shift per frame
    np.testing.assert_allclose(offset, np.broadcast_to(offset[:, :1], offset.shape), atol=1e-9)
    assert np.abs(offset).max() > 1e-3                     # the estimate had a depth error


def test_swaps_score_against_the_truth_and_the_truth_removes_wrong_observations(sequence):
    hand, estimate, track, truth = sequence
    # the paper's segment test: with the split one (the default) this sequence's estimated segments
    # give the true hand's segment count and target recall, so the swap below would show nothing
    rows, bins = contact_causes(hand, estimate, track, truth, ChainConfig(eps_depth=None))
    assert list(rows) == list(SWAPS)
    est = rows["estimate"]
    assert est["observations"] > 0 and bins["obs_wrong"] > 0 and est["wrong_removed"] == 0.0
    # the segments swap keeps the estimate's observations and changes only the segments
    assert rows["true_segments"]["obs_precision"] == est["obs_precision"]
    assert rows["true_segments"]["segments"] != est["segments"]
    # the truth fed to the construction: wrong observations removed, targets nearer the true points
    assert rows["truth"]["wrong_removed"] > 0.3
    assert rows["truth"]["target_err_mm"] < est["target_err_mm"]
    assert rows["true_hand"]["wrong_removed"] > 0.0 and rows["true_object"]["wrong_removed"] > 0.0
    distance_bins = [v for k, v in bins.items() if k.startswith("wrong_") and k.endswith("mm")]
    assert len(distance_bins) == 3 and sum(distance_bins) == pytest.approx(1.0)


def test_an_estimate_that_is_the_truth_leaves_nothing_to_remove(sequence):
    hand, estimate, track, truth = sequence
    perfect = copy.deepcopy(track)
    perfect.camera = estimate.camera
    rows, _ = contact_causes(hand, perfect, track, truth)
    for swap in SWAPS:
        assert rows[swap]["obs_precision"] == rows["estimate"]["obs_precision"], swap
        assert rows[swap]["target_precision"] == rows["estimate"]["target_precision"], swap
        assert np.isnan(rows[swap]["wrong_removed"]) or rows[swap]["wrong_removed"] == 0.0, swap


def _tune(root, out, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / "tune_contacts.py"), "--root", str(root),
                           "--out", str(out), *args], cwd=ROOT, capture_output=True, text=True, timeout=900)


def test_the_tuning_grid_runs_the_pipelines_chain_and_its_truth_fed_ceiling(root, tmp_path):
    grid = json.dumps({"max_distance": [0.05, 0.02], "depth_window": [None, 0.06], "depth_quantile": [0.05]})
    runs = {}
    for name, extra in (("estimate", ()), ("truth", ("--truth",))):
        done = _tune(root, tmp_path / f"{name}.json", "--grid", grid, *extra)
        assert done.returncode == 0, done.stderr[-2000:]
        runs[name] = json.loads((tmp_path / f"{name}.json").read_text())
        assert runs[name]["n_seq"] == 1 and len(runs[name]["results"]) == 4
        assert runs[name]["truth_fed"] == (name == "truth")
        for r in runs[name]["results"]:
            assert 0 <= r["target_precision"] <= 1 and r["n_stable_contacts"] > 0
    default = {"max_distance": 0.05, "gamma_n": 0.5, "depth_window": None, "depth_quantile": 0.05}
    pick = lambda run: next(r for r in run["results"] if r["setting"] == default)  # noqa: E731
    assert pick(runs["truth"])["target_err_mm"] < pick(runs["estimate"])["target_err_mm"]
    bad = _tune(root, tmp_path / "bad.json", "--grid", '{"max_distnce": [0.02]}')
    assert bad.returncode == 2 and "not ChainConfig fields: max_distnce" in bad.stderr
    assert not (tmp_path / "bad.json").exists()

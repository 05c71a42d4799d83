"""synthhoi-v3 (the default generator): reproducible, manipulation over most of the sequence, a
never-moved object fails the end-to-end thresholds, and the true hand holds its object in the
project's simulation-displacement test at the held frames."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import trimesh
from conftest import synth_folder

from c2dex_flow.geometry import ConvexDecompositionConfig, ObjectModel
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import pose_hand
from c2dex_flow.metrics.contact import evenly_spaced
from c2dex_flow.metrics.execution import execution_metrics
from c2dex_flow.sim.displacement import SDConfig, hand_pieces, simulation_displacement
from c2dex_flow.synth.config import PRESETS_V2, MotionV3, SynthConfig
from c2dex_flow.synth.generate import generate_sequence
from c2dex_flow.synth.layout import SequencePaths, read_gt
from c2dex_flow.synth.motion_v3 import PHASES_V3, plan_object_motion
from c2dex_flow.synth.objects import object_mesh
from c2dex_flow.synth.truth import ground_truth_in_camera

OBJECTS = ("005_tomato_soup_can", "055_baseball", "004_sugar_box", "061_foam_brick")
V3 = SynthConfig(n=3, seed=6, difficulty="medium", min_frames=40, max_frames=50, objects=OBJECTS)
SEQS = [f"seq_{i:04d}" for i in range(V3.n)]


@pytest.fixture(scope="module")
def hand():
    return load_human_hand("anny")


@pytest.fixture(scope="module")
def v3_dir(tmp_path_factory, hand):
    return synth_folder(tmp_path_factory, "synth_v3", V3, hand)


def _gt(v3_dir, seq):
    return read_gt(SequencePaths(v3_dir / seq))


def _static(poses: np.ndarray):
    static = np.repeat(poses[:1], len(poses), axis=0)
    return execution_metrics(static[:, :3, :3], static[:, :3, 3], poses[:, :3, :3], poses[:, :3, 3])


def test_default_generator_is_v3_with_v2_perception_noise(v3_dir):
    assert SynthConfig().generator == "synthhoi-v3"
    for seq in SEQS:
        meta = _gt(v3_dir, seq)["meta"]
        assert meta["generator"] == "synthhoi-v3" and meta["no_contact"] is False
        assert meta["noise"] == json.loads(json.dumps(dataclasses.asdict(PRESETS_V2["medium"])))


def test_v3_is_reproducible_from_seed_and_index(v3_dir, tmp_path, hand):
    generate_sequence(tmp_path, 1, V3, hand)
    a, b = v3_dir / "seq_0001", tmp_path / "seq_0001"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_manipulation_is_most_of_the_sequence(v3_dir, hand):
    placed = []
    for seq in SEQS:
        gt = _gt(v3_dir, seq)
        meta, poses = gt["meta"], gt["object_poses"]
        T, held, phases = meta["n_frames"], np.asarray(meta["held"], bool), meta["phases"]
        assert list(phases) == list(PHASES_V3)
        assert phases["approach"][0] == 0 and phases["approach"][1] <= 0.2 * T  # a short reach
        assert held.mean() > 0.6
        onset, end = phases["close"][1] - 1, phases["release"][0]
        assert not held[:onset].any() and held[onset:end].all() and not held[end:].any()
        moving = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) > 1e-9
        assert held[1:][moving].all() and held[:-1][moving].all()  # the object moves only while held
        # it never dips into the table, nor does the hand
        world = np.einsum("tij,vj->tvi", poses[:, :3, :3], gt["mesh"].vertices)
        lowest = world[..., 2].min(axis=1) + poses[:, 2, 3]
        assert lowest.min() > -2e-4
        h = gt["hand"]
        verts = pose_hand(hand, h["pose"], h["betas"], h["rot"], h["transl"]).vertices.numpy()
        assert verts[..., 2].min() > -0.002
        placed.append(meta["motion"]["placed"])
        if placed[-1]:  # back on the table, upright, and left there
            assert end < T and abs(lowest[-1]) < 1e-3 and not moving[end:].any()
        # pressed a few millimetres in, no deeper than the limit
        assert 0.001 < meta["hold"]["max_penetration_m"] < 0.005
    assert any(placed) and not all(placed)


def test_a_never_moved_object_fails_the_end_to_end_thresholds(v3_dir):
    for seq in SEQS:
        m = _static(_gt(v3_dir, seq)["object_poses"])
        assert not m.success_relaxed and (m.ate_pos_m > 0.10 or m.ate_rot_rad > 1.0), (seq, m)
    # the planner alone, on many draws and lengths (cheap: no grasp, no rendering)
    mesh = object_mesh("003_cracker_box")
    fails = []
    for k in range(60):
        rng = np.random.default_rng([5, k])
        plan = plan_object_motion(np.eye(4), int(rng.integers(30, 151)), 30.0, MotionV3(), rng, mesh.vertices)
        fails.append(not _static(plan.object_poses).success_relaxed)
    assert np.mean(fails) >= 0.95 and all(fails)


def test_the_true_hand_holds_its_object_at_the_held_frames(v3_dir, hand):
    """The evaluation's SD (camera frame, its gravity, the true object's CoACD parts) of the true
    hand at the held frames it simulates: the object stays in the hand (free fall: 10.4 cm)."""
    pieces = hand_pieces(hand.weights.numpy(), SDConfig().overlap)
    means = []
    for seq in SEQS:
        gt = _gt(v3_dir, seq)
        track = ground_truth_in_camera(gt)
        parts = ObjectModel.from_trimesh(track.object.mesh).convex_decomposition(
            ConvexDecompositionConfig(threshold=0.05, max_convex_hull=16, seed=0))
        h = track.hand
        verts = pose_hand(hand, h.pose, h.betas, h.rot, h.transl).vertices.numpy().astype(np.float64)
        frames = evenly_spaced(np.flatnonzero(gt["meta"]["held"]), 6)
        sds = [simulation_displacement(verts[t], pieces, parts, track.object.poses[t], track.gravity)
               for t in frames]
        assert max(sds) < 0.02, (seq, sds)
        means.append(np.mean(sds))
        recorded = gt["meta"]["stability"]
        assert recorded["sd_max_m"] <= recorded["sd_frame_limit_m"] and recorded["sd_mean_m"] < 0.01
    assert np.mean(means) < 0.01


def test_contact_labels_count_pressed_vertices(v3_dir):
    gt = _gt(v3_dir, SEQS[0])
    contact, dist = gt["contacts"]["contact"], gt["contacts"]["distance"]
    np.testing.assert_array_equal(contact, dist <= 0.003)
    held = np.asarray(gt["meta"]["held"], bool)
    assert contact[held].any(axis=1).all()
    pts = gt["contacts"]["contact_point"].astype(np.float64)
    assert np.abs(trimesh.proximity.signed_distance(gt["mesh"], pts)).max() < 5e-4

"""Baselines: dex-retargeting's vector (AnyTeleop) and DexPilot optimisers on the project's
Inspire URDF, and the GeoRT-style learned retargeter, each giving a valid joint trajectory of
the right length (also on a four-finger hand)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_retarget import HANDS, _motion

from c2dex_flow.retarget.baselines import (
    GeoRTConfig,
    dex_retarget,
    geort_retarget,
    load_geort,
    save_geort,
    train_geort,
    train_geort_hand,
)
from c2dex_flow.retarget.baselines.geort import finger_joints, human_tips
from c2dex_flow.retarget.baselines.geort_data import coverage, sample_human_keypoints
from c2dex_flow.robot import load_robot_hand

pytest.importorskip("dex_retargeting")


@pytest.fixture(autouse=True)
def _one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _valid(traj, hand, T):
    assert traj.q.shape == (T, len(hand.joint_names))
    assert traj.q_full.shape == (T, len(hand.full_joint_names))
    assert np.isfinite(traj.q_full).all()
    lo, hi = hand.limits[:, 0].numpy(), hand.limits[:, 1].numpy()
    assert (traj.q >= lo - 1e-6).all() and (traj.q <= hi + 1e-6).all()
    assert np.allclose(np.linalg.det(traj.wrist_rot), 1.0, atol=1e-6)


@pytest.mark.parametrize("method", ["vector", "dexpilot"])
@pytest.mark.parametrize("name", ["inspire", "quad"])
def test_dex_retargeting_baselines(method, name):
    hand = load_robot_hand(HANDS[name])
    q_true, kp = _motion(hand, T=15)
    traj = dex_retarget(hand, kp, method)
    _valid(traj, hand, 15)
    assert traj.method == {"vector": "anyteleop", "dexpilot": "dexpilot"}[method]
    assert traj.info["ms_per_frame"] > 0
    # a reachable motion of the robot itself is found again (joints within ~0.1 rad)
    assert np.median(np.abs(traj.q - q_true)) < 0.1


def test_dex_retargeting_leaves_no_temporary_files(tmp_path, monkeypatch):
    """The package copies the URDF into a `mkdtemp` folder it never removes; ours is gone."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    hand = load_robot_hand("inspire")
    dex_retarget(hand, _motion(hand, T=3)[1], "vector")
    assert list(tmp_path.iterdir()) == []
    assert tempfile.tempdir == str(tmp_path)


def test_dex_retargeting_rejects_unknown_method():
    with pytest.raises(ValueError, match="must be one of"):
        dex_retarget(load_robot_hand("inspire"), np.zeros((2, 21, 3)), "anyteleop2")


def test_geort_per_finger_joints():
    assert finger_joints(load_robot_hand("inspire")) == {
        "thumb": [0, 1], "index": [2], "middle": [3], "ring": [4], "little": [5]}
    shadow = finger_joints(load_robot_hand("shadow"))
    assert 0 not in sum(shadow.values(), [])  # the wrist moves every finger: not a finger joint
    assert set(finger_joints(load_robot_hand(HANDS["quad"]))) == {"thumb", "index", "middle", "ring"}


@pytest.mark.parametrize("name", ["inspire", "quad"])
def test_geort_trains_saves_and_retargets(name, tmp_path):
    torch.manual_seed(0)
    hand = load_robot_hand(HANDS[name])
    _, kp = _motion(hand, T=40, seed=2)
    cfg = GeoRTConfig(fk_samples=2000, fk_steps=150, ik_steps=60, ik_batch=64, coverage_samples=256)
    model = train_geort(hand, [kp[:20], kp[20:]], cfg)
    traj = geort_retarget(model, hand, kp)
    _valid(traj, hand, 40)
    assert traj.method == "geort"
    save_geort(model, tmp_path / "geort.pt")
    again = geort_retarget(load_geort(tmp_path / "geort.pt", hand), hand, kp)
    assert np.allclose(again.q_full, traj.q_full)


def test_geort_training_depends_on_its_seed_alone():
    """The same config trains the same networks whatever the global random stream did before
    (a pool worker runs other tasks first); another seed trains other ones."""
    hand = load_robot_hand("inspire")
    _, kp = _motion(hand, T=20, seed=2)
    cfg = GeoRTConfig(fk_samples=500, fk_steps=20, ik_steps=10, ik_batch=32, coverage_samples=64)
    torch.manual_seed(123)
    a = train_geort(hand, kp, cfg).state_dict()
    torch.rand(1000)   # the global generator moves on, as other tasks in the process would
    state = torch.random.get_rng_state()
    b = train_geort(hand, kp, cfg).state_dict()
    assert torch.equal(torch.random.get_rng_state(), state)   # the caller's stream untouched
    c = train_geort(hand, kp, dataclasses.replace(cfg, seed=1)).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["fk.0.0.weight"], c["fk.0.0.weight"])


def test_geort_hand_data_covers_a_sequence_and_mirrors():
    """The hand-only training data (no sequence) covers a synthetic grasp's fingertips, and the
    left hand's is the mirror image of the right's."""
    hand = load_robot_hand("inspire")
    right = sample_human_keypoints("right", 2000, seed=0)
    left = sample_human_keypoints("left", 2000, seed=0)
    assert right.shape == (2000, 21, 3)
    fingers = list(hand.fingers)
    tips_r = human_tips(hand, right, fingers)
    tips_l = human_tips(load_robot_hand("inspire", side="left"), left, fingers)
    assert np.allclose(np.abs(tips_r).mean(0), np.abs(tips_l).mean(0), atol=2e-3)
    # a curled grasp pose of another hand shape lies within a few mm of the training tips
    from c2dex_flow.hand import load_human_hand
    from c2dex_flow.synth.grasp import curl_template

    human = load_human_hand("anny")
    shape = torch.zeros(1, 10)
    shape[0, :4] = torch.tensor([0.5, -0.5, 0.3, 0.0])
    poses = torch.stack([curl_template(a) for a in np.linspace(0, 1, 11)])
    with torch.no_grad():
        kp = human(poses, shape).keypoints.double().numpy()
    gap = coverage(tips_r, human_tips(hand, kp, fingers))
    assert np.median(gap) < 0.006


def test_geort_trained_per_hand_without_a_sequence(tmp_path):
    hand = load_robot_hand("inspire")
    cfg = GeoRTConfig(fk_samples=2000, fk_steps=100, ik_steps=40, ik_batch=64,
                      coverage_samples=256, human_samples=1000)
    model = train_geort_hand(hand, cfg)
    save_geort(model, tmp_path / "geort.pt")
    _, kp = _motion(hand, T=30, seed=3)
    traj = geort_retarget(load_geort(tmp_path / "geort.pt", hand), hand, kp)
    _valid(traj, hand, 30)
    assert np.allclose(traj.q_full, geort_retarget(model, hand, kp).q_full)

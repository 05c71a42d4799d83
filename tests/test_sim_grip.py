"""The squeezing servo targets (`sim/grip.py`) and the initial-pose registration
(`sim/alignment.py`) on the real Inspire description and a real object SDF."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.alignment import initial_registration, register_poses
from c2dex_flow.sim.grip import GripConfig, pad_contact, squeeze_targets

RADIUS = 0.02


@pytest.fixture(scope="module")
def setup():
    hand = load_robot_hand("inspire")
    lim = hand.limits.numpy()
    q = np.tile(0.3 * lim[:, 1], (3, 1))                     # half-closed, three frames
    wrist_rot = Rotation.from_rotvec([[0.3, -0.2, 0.5]] * 3).as_matrix()
    wrist_t = np.tile([0.1, -0.05, 0.4], (3, 1))
    index = hand.pad_names.index("index")
    with torch.no_grad():
        pads = hand.pads(torch.as_tensor(q[:1])).positions[0].numpy()
    pad = pads[index]
    # a sphere 5 mm beyond the index pad, along the pad's flexion direction (its normal)
    normal = hand.pads(torch.as_tensor(q[:1])).normals[0, index].numpy()
    centre_base = pad + (RADIUS + 0.005) * normal
    centre = wrist_rot[0] @ centre_base + wrist_t[0]
    obj = ObjectModel.from_trimesh(trimesh.creation.icosphere(subdivisions=4, radius=RADIUS), name="ball")
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, 3] = centre
    poses[2, :3, 3] += 0.3                                   # frame 2: the ball far away

    def sdf(p):
        return obj.sdf(torch.as_tensor(p)).numpy()

    return hand, q, wrist_rot, wrist_t, sdf, poses


def test_pad_contact_measures_distance_and_inward_direction(setup):
    hand, q, wr, wt, sdf, poses = setup
    contact = pad_contact(hand, q, wr, wt, sdf, poses)
    i = list(hand.fingers).index("index")
    assert contact.phi[0, i] == pytest.approx(0.005, abs=1e-3)
    normal = hand.pads(torch.as_tensor(q[:1])).normals[0, hand.pad_names.index("index")].numpy()
    assert contact.inward[0, i] @ normal > 0.95              # into the ball: along the pad normal
    assert np.linalg.norm(contact.inward[0], axis=1) == pytest.approx(np.ones(len(hand.fingers)))


def test_squeeze_presses_the_near_pad_in_and_keeps_the_rest(setup):
    hand, q, wr, wt, sdf, poses = setup
    cfg = GripConfig(enabled=True, depth=0.01, gate=0.01)
    contact = pad_contact(hand, q, wr, wt, sdf, poses)
    grips = contact.phi < cfg.gate
    assert grips[0].sum() == 1 and not grips[2].any()
    target = squeeze_targets(hand, q, contact, cfg)
    after = pad_contact(hand, target, wr, wt, sdf, poses)
    i = list(hand.fingers).index("index")
    assert after.phi[0, i] < -0.005                           # the index pad now inside the ball
    others = [k for k in range(len(hand.fingers)) if k != i]
    with torch.no_grad():
        before_pads = hand.tip_positions(torch.as_tensor(q)).numpy()
        after_pads = hand.tip_positions(torch.as_tensor(target)).numpy()
    assert np.abs(after_pads[0, others] - before_pads[0, others]).max() < 2e-3
    np.testing.assert_array_equal(target[2], q[2])            # nothing near: the trajectory's own joints
    lim = hand.limits.numpy()
    assert (target >= lim[:, 0] - 1e-12).all() and (target <= lim[:, 1] + 1e-12).all()


def test_squeeze_disabled_or_a_tight_gate_changes_nothing(setup):
    hand, q, wr, wt, sdf, poses = setup
    contact = pad_contact(hand, q, wr, wt, sdf, poses)
    np.testing.assert_array_equal(squeeze_targets(hand, q, contact, GripConfig(enabled=False)), q)
    np.testing.assert_array_equal(squeeze_targets(hand, q, contact, GripConfig(enabled=True, gate=0.001)), q)


def test_initial_registration_carries_the_estimate_onto_the_truth():
    rng = np.random.default_rng(3)
    est, true = np.eye(4), np.eye(4)
    est[:3, :3], est[:3, 3] = Rotation.random(random_state=1).as_matrix(), rng.normal(size=3)
    true[:3, :3], true[:3, 3] = Rotation.random(random_state=2).as_matrix(), rng.normal(size=3)
    T = initial_registration(est, true)
    np.testing.assert_allclose(T @ est, true, atol=1e-12)
    rot, t = register_poses(T, est[None, :3, :3], est[None, :3, 3])
    np.testing.assert_allclose(rot[0], true[:3, :3], atol=1e-12)
    np.testing.assert_allclose(t[0], true[:3, 3], atol=1e-12)
    bad = est.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        initial_registration(bad, true)

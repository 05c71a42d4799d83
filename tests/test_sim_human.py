"""The human's own hand in the execution physics (sim/human.py): rigid pieces, the squeeze, and
a welded pair of pieces that carries a box only when it squeezes (welded bodies move with real
velocity, so friction carries the box; a pose that only touches holds nothing)."""

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.sim.human import (
    HumanHandPhysics,
    PieceMotion,
    human_scene_xml,
    piece_motion,
    press_into,
    replay_human,
)
from c2dex_flow.sim.scene import SceneConfig

DOWN = np.array([0.0, 0.0, -1.0])


def _two_bone_hand(T: int, seed: int = 0):
    """Two 20-vertex groups, each skinned to one bone, each moving rigidly: (vertices (T, 40, 3),
    weights (40, 2))."""
    rng = np.random.default_rng(seed)
    rest = [rng.normal(scale=0.01, size=(20, 3)), rng.normal(scale=0.01, size=(20, 3)) + [0.05, 0, 0]]
    verts = np.zeros((T, 40, 3))
    for b, shape in enumerate(rest):
        R = Rotation.from_rotvec(rng.normal(scale=0.5, size=(T, 3))).as_matrix()
        t = rng.normal(scale=0.1, size=(T, 3))
        verts[:, 20 * b:20 * b + 20] = np.einsum("tij,nj->tni", R, shape) + t[:, None]
    weights = np.zeros((40, 2))
    weights[:20, 0] = weights[20:, 1] = 1.0
    return verts, weights


def test_piece_motion_recovers_rigid_bones_exactly():
    verts, weights = _two_bone_hand(T=6)
    motion = piece_motion(verts, weights, ref=3)
    assert len(motion.shapes) == 2 and motion.pos.shape == (6, 2, 3) and motion.quat.shape == (6, 2, 4)
    assert motion.fit_residual_m < 1e-9
    for k, idx in enumerate((np.arange(20), np.arange(20, 40))):
        q = motion.quat[:, k]
        R = Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], axis=1)).as_matrix()
        np.testing.assert_allclose(np.einsum("tij,nj->tni", R, motion.shapes[k]) + motion.pos[:, k, None],
                                   verts[:, idx], atol=1e-9)


def test_piece_motion_reports_a_bone_that_deforms():
    verts, weights = _two_bone_hand(T=4)
    verts[2, 0] += [0.004, 0.0, 0.0]           # one vertex off its bone's rigid motion
    assert piece_motion(verts, weights, ref=0).fit_residual_m > 0.002


@pytest.mark.parametrize("bad, message", [(np.full((3, 40, 3), np.nan), "NaN"), (np.zeros((3, 40)), "shape")])
def test_piece_motion_rejects_bad_vertices(bad, message):
    with pytest.raises(ValueError, match=message):
        piece_motion(bad, np.eye(2)[np.zeros(40, int)], ref=0)


def test_physics_config_is_checked():
    with pytest.raises(ValueError, match="sim.human: press = -0.01"):
        HumanHandPhysics(press=-0.01)


def _box_sdf(half: np.ndarray):
    return ObjectModel.from_trimesh(trimesh.creation.box(2 * half)).sdf


def test_press_moves_near_pieces_inward_in_held_frames_only():
    half = np.array([0.02, 0.02, 0.02])
    # piece 0 touches the box's +x face, piece 1 is 5 cm away from it
    verts = np.zeros((3, 40, 3))
    verts[:, :20] = np.random.default_rng(1).normal(scale=0.002, size=(20, 3)) + [0.023, 0, 0]
    verts[:, 20:] = np.random.default_rng(2).normal(scale=0.002, size=(20, 3)) + [0.1, 0, 0]
    weights = np.zeros((40, 2))
    weights[:20, 0] = weights[20:, 1] = 1.0
    motion = piece_motion(verts, weights, ref=0)
    held = np.array([False, True, True])
    pressed = press_into(motion, verts, np.tile(np.eye(4), (3, 1, 1)), held, _box_sdf(half),
                         depth=0.004, gate=0.005)
    moved = pressed.pos - motion.pos
    np.testing.assert_allclose(moved[0], 0.0)                              # not held
    np.testing.assert_allclose(moved[1:, 0], [[-0.004, 0, 0]] * 2, atol=1e-4)   # into the +x face
    np.testing.assert_allclose(moved[1:, 1], 0.0)                          # beyond the gate


def _pinch(T: int, lift: float, touch: float) -> PieceMotion:
    """Two 1 cm plates on the ±x faces of a 4 cm box resting on z = 0 (centre 2 cm up), `touch` m
    off the faces, closing in over the first quarter, then rising by `lift` m."""
    plate = trimesh.creation.box((0.01, 0.03, 0.03)).vertices
    rise = np.clip((np.arange(T) - T / 4) / (T / 2), 0, 1) * lift
    pos = np.zeros((T, 2, 3))
    for k, side in enumerate((1.0, -1.0)):
        gap = np.clip(1 - np.arange(T) / (T / 4), 0, 1) * 0.02 + touch
        pos[:, k, 0] = side * (0.02 + 0.005 + gap)
        pos[:, k, 2] = 0.02 + rise
    quat = np.tile([1.0, 0, 0, 0], (T, 2, 1))
    return PieceMotion([np.arange(8), np.arange(8, 16)], [plate, plate], pos, quat, 0.0)


@pytest.mark.parametrize("press, lifted", [(0.004, True), (0.0, False)])
def test_welded_pieces_carry_a_box_only_when_they_squeeze(press, lifted):
    import mujoco

    T = 40
    half = np.array([0.02, 0.02, 0.02])
    box = trimesh.creation.box(2 * half)
    pose0 = np.eye(4)
    pose0[2, 3] = 0.02
    motion = _pinch(T, lift=0.1, touch=0.0005)     # a pose that almost touches, as a kinematic copy does
    held = np.arange(T) >= T // 4
    # the squeeze, as press_into computes it from each plate's vertices
    verts = np.concatenate([motion.shapes[k][None] + motion.pos[:, k, None] for k in range(2)], axis=1)
    poses = np.tile(pose0, (T, 1, 1))
    poses[:, 2, 3] += np.clip((np.arange(T) - T / 4) / (T / 2), 0, 1) * 0.1
    pressed = press_into(motion, verts, poses, held, _box_sdf(half), press, 0.005)
    model = mujoco.MjModel.from_xml_string(human_scene_xml(pressed, [box], pose0, DOWN, SceneConfig()))
    rep = replay_human(model, pressed, fps=30.0)
    assert rep.valid
    rise = rep.obj_transl[-1, 2] - pose0[2, 3]
    if lifted:
        assert rise > 0.08 and rep.force[held].min() > 1.0
    else:
        assert rise < 0.01


def test_scene_rejects_an_object_without_parts():
    with pytest.raises(ValueError, match="no convex parts"):
        human_scene_xml(_pinch(4, 0.0, 0.0), [], np.eye(4), DOWN, SceneConfig())


def test_sdf_gradient_is_the_outward_normal():
    # press_into relies on it: −∇φ points into the object
    sdf = _box_sdf(np.array([0.02, 0.02, 0.02]))
    p = torch.tensor([[0.03, 0.0, 0.0]], dtype=torch.float64, requires_grad=True)
    (g,) = torch.autograd.grad(sdf(p).sum(), p)
    np.testing.assert_allclose(g.numpy()[0], [1.0, 0.0, 0.0], atol=0.05)

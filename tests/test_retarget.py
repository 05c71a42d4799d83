"""Retargeting library: interaction-mesh Laplacian, joint limits, penetration, contact targets,
the robot-trajectory Parquet format, and Inspire, Shadow and a four-finger hand through the
same init + solve path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.robot_traj import RobotTrajectory, read_robot_trajectory, write_robot_trajectory
from c2dex_flow.retarget import (
    InitConfig,
    InteractionMesh,
    RetargetInputs,
    RetargetObjective,
    SolveConfig,
    delaunay_edges,
    finger_targets,
    laplacian_coordinates,
    neighbour_weights,
    retarget_init,
    retarget_solve,
)
from c2dex_flow.retarget.params import MotionParams
from c2dex_flow.retarget.solve import params_from
from c2dex_flow.robot import load_robot_hand

QUAD = Path(__file__).parent / "fixtures" / "quad_hand" / "quad_hand.yaml"
HANDS = {"inspire": "inspire", "shadow": "shadow", "quad": str(QUAD)}


@pytest.fixture(autouse=True)
def _one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def box():
    return ObjectModel.from_trimesh(trimesh.creation.box((0.04, 0.04, 0.04)), name="box")


def _motion(hand, T=12, seed=0):
    """A smooth joint path inside the limits and the world keypoints of the hand following it
    (a four-finger hand gets a human little finger beside its ring finger)."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.limits[:, 0].double(), hand.limits[:, 1].double()
    s = torch.linspace(0, 1, T, dtype=torch.float64)[:, None]
    q = lo + (hi - lo) * (0.2 + 0.5 * s * torch.rand(1, len(lo), generator=g, dtype=torch.float64))
    kp = hand.keypoints(q.to(hand.limits.dtype)).positions.double().numpy()
    if not bool(hand.keypoint_mask[17]):
        kp[:, 17:] = kp[:, 13:17] + np.array([0.0, -0.022, 0.0])
    return q.numpy(), kp


# ---------------------------------------------------------------- Laplacian
def test_laplacian_of_a_tetrahedron_and_its_centre():
    a = 0.1
    tet = a / np.sqrt(8) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    pts = np.vstack([tet, np.zeros(3)])
    edges = delaunay_edges(pts)
    assert len(edges) == 10  # 6 tetrahedron edges + 4 spokes to the centre
    rows, cols, w = neighbour_weights(pts, edges)
    delta = laplacian_coordinates(pts, rows, cols, w)
    assert np.allclose(delta[4], 0.0)  # the centre is the mean of its equidistant neighbours
    radius = a * np.sqrt(6) / 4
    w_vertex = (1 / a) / (3 / a + 1 / radius)
    # δ(v0) = v0 − w_v (v1 + v2 + v3) − w_c · 0 = (1 + w_v) v0
    assert np.allclose(delta[:4], (1 + w_vertex) * tet)


def test_weights_of_each_vertex_sum_to_one():
    pts = np.random.default_rng(0).normal(size=(40, 3))
    rows, _, w = neighbour_weights(pts, delaunay_edges(pts))
    sums = np.bincount(rows, weights=w, minlength=len(pts))
    assert np.allclose(sums, 1.0) and (w > 0).all()


def test_delaunay_of_coplanar_points_still_gives_a_mesh():
    grid = np.stack(np.meshgrid(np.arange(3.0), np.arange(3.0), [0.0]), -1).reshape(-1, 3)
    assert len(delaunay_edges(grid)) >= 8


def test_laplacian_loss_is_zero_when_robot_equals_human(box):
    rng = np.random.default_rng(1)
    T, K = 4, 9
    human = np.concatenate([rng.normal(scale=0.05, size=(T, K, 3)),
                            np.tile(box.sample(30, 42).points, (T, 1, 1))], 1)
    mesh = InteractionMesh(human, K, torch.float64)
    same = torch.as_tensor(human[:, :K])
    assert float(mesh.loss(same)) == pytest.approx(0.0, abs=1e-20)
    moved = same + 0.01 * torch.as_tensor(rng.normal(size=(T, K, 3)))
    full = torch.cat([moved, torch.as_tensor(human[:, K:])], 1)
    # the restricted-column loss equals the full Laplacian difference
    expected = (mesh.apply(full) - mesh.apply(torch.as_tensor(human))).square().sum() / T
    assert float(mesh.loss(moved)) == pytest.approx(float(expected), rel=1e-9) and expected > 0


def test_objective_laplacian_term_zero_on_the_human_itself(box):
    hand = load_robot_hand("inspire", dtype=torch.float64)
    q, kp = _motion(hand, T=5)
    T = len(q)
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = [0.06, 0.0, 0.1]
    inputs = RetargetInputs(kp, box, poses, np.zeros((T, 5), bool), np.zeros((T, 5, 3)))
    objective = RetargetObjective(hand, inputs, SolveConfig())
    rot = torch.eye(3, dtype=torch.float64).expand(T, 3, 3)
    terms = objective.terms(torch.as_tensor(q), rot, torch.zeros(T, 3, dtype=torch.float64))
    assert float(terms["lap"]) == pytest.approx(0.0, abs=1e-20)
    assert float(terms["contact"]) == 0.0


# ---------------------------------------------------------------- limits, penetration
def test_joint_limits_are_never_violated(box):
    hand = load_robot_hand("inspire")
    _, kp = _motion(hand, T=8)
    far = kp * 3.0  # far out of reach: the optimiser pushes every joint to a limit
    lo, hi = hand.limits[:, 0].numpy(), hand.limits[:, 1].numpy()
    init = retarget_init(hand, far, InitConfig(iterations=30, coarse_iterations=0))
    adam = retarget_init(hand, far, InitConfig(solver="adam", iterations=80, coarse_iterations=0, lr=0.5))
    assert (adam.q >= lo).all() and (adam.q <= hi).all()
    lo, hi = hand.limits[:, 0].numpy(), hand.limits[:, 1].numpy()
    assert (init.q >= lo).all() and (init.q <= hi).all()
    poses = np.tile(np.eye(4), (8, 1, 1))
    inputs = RetargetInputs(far, box, poses, np.ones((8, 5), bool), far[:, [4, 8, 12, 16, 20]])
    out = retarget_solve(hand, init, inputs, SolveConfig(iterations=60, lr=0.5, lr_final=0.5))
    assert (out.q >= lo).all() and (out.q <= hi).all()
    params = MotionParams(hand.limits, torch.as_tensor(init.q, dtype=torch.float32),
                          torch.eye(3).expand(8, 3, 3), torch.zeros(8, 3))
    with torch.no_grad():
        params.u.mul_(1e3)  # any parameter value maps inside the limits
    q = params.joints()
    assert (q >= hand.limits[:, 0]).all() and (q <= hand.limits[:, 1]).all()


def test_penetration_pushes_a_finger_out_of_a_box(box):
    hand = load_robot_hand("inspire")
    T = 3
    q = hand.rest_pose().expand(T, -1).double().numpy()
    kp = hand.keypoints(torch.as_tensor(q, dtype=torch.float32)).positions.double().numpy()
    tip = kp[0, 8]  # index tip at rest; put the box so the tip is 8 mm inside its top face
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = tip + np.array([0.0, 0.0, -0.02 + 0.008])
    inputs = RetargetInputs(kp, box, poses, np.zeros((T, 5), bool), np.zeros((T, 5, 3)))
    full = hand.expand(torch.as_tensor(q, dtype=torch.float32)).double().numpy()
    init = RobotTrajectory(hand.ref, hand.side, hand.full_joint_names, hand.joint_names, full,
                           np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), np.zeros((T, 5), bool))
    cfg = SolveConfig(iterations=300, use_lap=False, use_contact=False)

    def depth(traj):
        obj = RetargetObjective(hand, inputs, cfg)
        centres = hand.collision_spheres(torch.as_tensor(traj.q, dtype=torch.float32)).centres
        world = centres @ torch.as_tensor(traj.wrist_rot, dtype=torch.float32).transpose(-1, -2) \
            + torch.as_tensor(traj.wrist_transl, dtype=torch.float32)[:, None]
        local = world - obj.obj_transl[:, None]
        return float((hand.sphere_radii - box.sdf(local)).max())

    before = depth(init)
    out = retarget_solve(hand, init, inputs, cfg)
    assert before > 0.008
    assert depth(out) < 0.001
    assert out.info["terms"]["pene"] < 1e-6


def test_approach_margin_widens_before_the_first_and_after_the_last_active_frame():
    from c2dex_flow.retarget.solve import approach_margin

    active = np.zeros(14, bool)
    active[[4, 5, 8, 9]] = True          # a gap of two frames inside the grasp
    m = approach_margin(active, SolveConfig(approach_clearance=0.01, approach_frames=2, pene_margin=0.001))
    assert m == pytest.approx([0.011, 0.011, 0.011, 0.006, 0.001, 0.001, 0.001, 0.001, 0.001, 0.001,
                               0.006, 0.011, 0.011, 0.011])
    off = approach_margin(active, SolveConfig(approach_clearance=0.0, pene_margin=0.001))
    assert off == pytest.approx(np.full(14, 0.001))
    none = approach_margin(np.zeros(5, bool), SolveConfig(approach_clearance=0.01))
    assert none == pytest.approx(np.zeros(5))  # nothing to approach: the paper's margin
    for bad in (-0.01, float("nan")):
        with pytest.raises(ValueError, match="approach_clearance"):
            SolveConfig(approach_clearance=bad)


@pytest.mark.parametrize("clearance", [0.0, 0.01])
def test_the_approach_clearance_holds_the_hand_off_the_object_before_the_grasp(box, clearance):
    """A fingertip 3 mm above a box in the frames before the first active contact: with
    `approach_clearance` the solve lifts it to the clearance there, and leaves the grasp frame."""
    hand = load_robot_hand("inspire")
    T = 4
    q = hand.rest_pose().expand(T, -1).double().numpy()
    kp = hand.keypoints(torch.as_tensor(q, dtype=torch.float32)).positions.double().numpy()
    centres = hand.collision_spheres(torch.as_tensor(q, dtype=torch.float32))
    low = int(torch.argmin(centres.centres[0, :, 2] - centres.radii))   # the lowest sphere
    bottom = float(centres.centres[0, low, 2] - centres.radii[low])
    poses = np.tile(np.eye(4), (T, 1, 1))
    x, y = (float(v) for v in centres.centres[0, low, :2])
    poses[:, :3, 3] = [x, y, bottom - 0.003 - 0.02]   # the box's top face 3 mm below it
    active = np.zeros((T, 5), bool)
    active[3, 1] = True                    # the grasp starts in the last frame
    inputs = RetargetInputs(kp, box, poses, active, np.zeros((T, 5, 3)))
    full = hand.expand(torch.as_tensor(q, dtype=torch.float32)).double().numpy()
    init = RobotTrajectory(hand.ref, hand.side, hand.full_joint_names, hand.joint_names, full,
                           np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), active)
    cfg = SolveConfig(iterations=300, use_lap=False, use_contact=False, lambda_smooth=0.0,
                      approach_clearance=clearance, approach_frames=1)

    def gaps(traj):
        sph = hand.collision_spheres(torch.as_tensor(traj.q, dtype=torch.float32))
        world = sph.centres @ torch.as_tensor(traj.wrist_rot, dtype=torch.float32).transpose(-1, -2) \
            + torch.as_tensor(traj.wrist_transl, dtype=torch.float32)[:, None]
        local = world - torch.as_tensor(poses[:, :3, 3], dtype=torch.float32)[:, None]
        return (box.sdf(local.reshape(-1, 3)).reshape(T, -1) - sph.radii).min(dim=1).values.numpy()

    before, after = gaps(init), gaps(retarget_solve(hand, init, inputs, cfg))
    assert before == pytest.approx(np.full(T, 0.003), abs=2e-4)
    if clearance:
        assert (after[:3] > 0.0095).all()          # held off by the clearance before the grasp
    else:
        assert after[:3] == pytest.approx(before[:3], abs=2e-4)   # the paper's solve: untouched
    assert after[3] == pytest.approx(0.003, abs=5e-4)               # the grasp frame keeps its margin 0


# ---------------------------------------------------------------- contacts
def test_finger_targets_average_per_finger_and_frame():
    vertex_finger = np.array([0, 0, 1, -1, 4])
    frame = np.array([0, 0, 0, 1, 2, 2])
    vertex = np.array([0, 1, 2, 3, 4, 2])
    pts = np.arange(18, dtype=float).reshape(6, 3)
    active, target = finger_targets(frame, vertex, pts, vertex_finger, 3)
    assert active.tolist() == [[True, True, False, False, False], [False] * 5,
                               [False, True, False, False, True]]
    assert np.allclose(target[0, 0], pts[:2].mean(0)) and np.allclose(target[2, 4], pts[4])


def test_palm_targets_average_the_palm_vertices_per_frame():
    from c2dex_flow.retarget.contacts import palm_targets

    vertex_finger = np.array([0, -1, 1, -1])
    frame = np.array([0, 0, 1, 2, 2])
    vertex = np.array([1, 3, 0, 2, 1])
    pts = np.arange(15, dtype=float).reshape(5, 3)
    active, target = palm_targets(frame, vertex, pts, vertex_finger, 4)
    assert active.tolist() == [True, False, True, False]
    assert np.allclose(target[0], pts[:2].mean(0)) and np.allclose(target[2], pts[4])
    assert not target[[1, 3]].any()


def test_the_palm_term_brings_the_palm_pad_to_its_target(box):
    """With `lambda_palm` the solve moves the robot's palm pad onto the human palm's target
    (4 cm off at the start); without it the palm stays where the keypoints put it."""
    hand = load_robot_hand("inspire")
    q, kp = _motion(hand, T=6)
    T = len(q)
    init = retarget_init(hand, kp, InitConfig(stride=3))
    palm = hand.pad_names.index("palm")

    def palm_world(traj):
        local = hand.pads(torch.as_tensor(traj.q, dtype=torch.float32)).positions[:, palm].double().numpy()
        return np.einsum("tij,tj->ti", traj.wrist_rot, local) + traj.wrist_transl

    target = palm_world(init) + np.array([0.0, 0.04, 0.0])
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = [1.0, 0.0, 0.0]                  # the object far away: no contact, no penetration
    inputs = RetargetInputs(kp, box, poses, np.zeros((T, 5), bool), np.zeros((T, 5, 3)),
                            palm_active=np.ones(T, bool), palm_targets=target)

    def palm_error(cfg):
        out = retarget_solve(hand, init, inputs, cfg)
        return float(np.linalg.norm(palm_world(out) - target, axis=1).max())

    assert palm_error(SolveConfig(iterations=200)) > 0.035
    assert palm_error(SolveConfig(iterations=200, lambda_palm=2e5)) < 0.01


# ---------------------------------------------------------------- one path for every hand
@pytest.mark.parametrize("name", list(HANDS))
def test_every_hand_goes_through_init_solve_and_parquet(name, box, tmp_path):
    hand = load_robot_hand(HANDS[name])
    q_true, kp = _motion(hand, T=10)
    T = len(kp)
    pads = hand.pads(torch.as_tensor(q_true, dtype=torch.float32)).positions.double().numpy()
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = kp[:, 8] + np.array([0.03, 0.0, 0.0])
    active = np.zeros((T, 5), bool)
    active[:, :2] = True
    active[:, 4] = True  # the human little finger: dropped on a four-finger hand
    targets = np.zeros((T, 5, 3))
    for k, f in enumerate(("thumb", "index")):
        targets[:, k] = pads[:, hand.pad_names.index(f)]
    inputs = RetargetInputs(kp, box, poses, active, targets)
    init = retarget_init(hand, kp, InitConfig(stride=3))
    out = retarget_solve(hand, init, inputs, SolveConfig(iterations=40))
    assert out.q.shape == (T, len(hand.joint_names))
    assert out.q_full.shape == (T, len(hand.full_joint_names))
    lo, hi = hand.limits[:, 0].numpy(), hand.limits[:, 1].numpy()
    assert (out.q >= lo).all() and (out.q <= hi).all()
    assert out.contact_active[:, 4].any() == ("little" in hand.fingers)
    assert np.allclose(np.linalg.det(out.wrist_rot), 1.0, atol=1e-5)
    path = tmp_path / "robot.parquet"
    write_robot_trajectory(path, out)
    back = read_robot_trajectory(path)
    assert back.full_joint_names == hand.full_joint_names and back.actuated == hand.joint_names
    assert np.allclose(back.q_full, out.q_full) and np.allclose(back.wrist_rot, out.wrist_rot)
    assert (back.contact_active == out.contact_active).all() and back.method == "c2dex"
    assert load_robot_hand(back.hand).joint_names == hand.joint_names
    assert np.allclose(back.joint(hand.full_joint_names[0]), out.q_full[:, 0])


def test_init_reproduces_a_reachable_motion():
    hand = load_robot_hand("inspire")
    _, kp = _motion(hand, T=24, seed=3)
    rot = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # the hand turned about z and moved
    kp_world = kp @ rot.T + np.array([0.3, -0.1, 0.2])
    init = retarget_init(hand, kp_world)
    k = hand.keypoints(torch.as_tensor(init.q, dtype=torch.float32)).positions.double().numpy()
    world = np.einsum("tij,tkj->tki", init.wrist_rot, k) + init.wrist_transl[:, None]
    err = np.linalg.norm(world - kp_world, axis=-1)
    assert np.median(err) < 0.002 and err.max() < 0.015


def test_robot_trajectory_reader_names_the_problem(tmp_path):
    bad = tmp_path / "x.parquet"
    with pytest.raises(FormatError, match="no such robot trajectory file"):
        read_robot_trajectory(bad)
    from c2dex_flow.flow.tables import write_table

    write_table(bad, {"frame": np.arange(3)}, {"schema": "other/1"})
    with pytest.raises(FormatError, match=r"x.parquet: schema 'other/1', expected 'robot_traj/1'"):
        read_robot_trajectory(bad)


def test_params_start_where_the_trajectory_is():
    hand = load_robot_hand("inspire")
    q, kp = _motion(hand, T=4)
    init = retarget_init(hand, kp, InitConfig(iterations=5, coarse_iterations=0))
    q0, rot, transl = params_from(hand, init, 0.05)()
    assert np.allclose(q0.detach().numpy(), init.q, atol=1e-3)
    assert np.allclose(rot.detach().numpy(), init.wrist_rot, atol=1e-6)


def test_bool_tensor_columns_read_back(tmp_path):
    """Ground-truth contact labels are (T, V) bool tensors; Arrow's to_tensor refuses bool."""
    from c2dex_flow.flow.tables import read_table, write_table

    labels = np.random.default_rng(0).uniform(size=(5, 7)) > 0.5
    write_table(tmp_path / "c.parquet", {"contact": labels})
    back = read_table(tmp_path / "c.parquet")["contact"]
    assert back.dtype == bool and (back == labels).all()


def test_a_hand_without_pads_or_keypoints_still_solves(box, tmp_path):
    """A bare URDF (no map): no pads, no keypoints; only penetration and smoothness act."""
    bare = tmp_path / "bare.urdf"
    bare.write_text(QUAD.with_suffix(".urdf").read_text())
    hand = load_robot_hand(bare)
    assert hand.pad_names == [] and not hand.keypoint_mask.any()
    T = 3
    kp = np.random.default_rng(0).normal(scale=0.05, size=(T, 21, 3))
    full = hand.expand(hand.rest_pose().expand(T, -1)).double().numpy()
    init = RobotTrajectory(hand.ref, hand.side, hand.full_joint_names, hand.joint_names, full,
                           np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), np.zeros((T, 5), bool))
    poses = np.tile(np.eye(4), (T, 1, 1))
    inputs = RetargetInputs(kp, box, poses, np.ones((T, 5), bool), kp[:, [4, 8, 12, 16, 20]])
    out = retarget_solve(hand, init, inputs, SolveConfig(iterations=5, use_lap=False))
    assert out.q.shape == (T, 16) and not out.contact_active.any()


# ---------------------------------------------------------------- fused iteration path
def test_fused_nodes_match_autograd():
    """The hand-written backwards (exp map, sphere overlap, smoothness)
    against torch's numerical gradients, and their values against the plain formulas."""
    from c2dex_flow.hand.rotation import axis_angle_to_matrix
    from c2dex_flow.retarget.expmap import ref_exp
    from c2dex_flow.retarget.fused import sphere_overlap, temporal_smoothness

    g = torch.Generator().manual_seed(0)
    f64 = torch.float64
    ref = axis_angle_to_matrix(torch.randn(6, 3, generator=g, dtype=f64))
    omega = torch.randn(6, 3, generator=g, dtype=f64)
    omega[::2] *= 1e-5  # both branches of the series / closed form
    omega.requires_grad_(True)
    assert torch.allclose(ref_exp(ref, omega), ref @ axis_angle_to_matrix(omega), atol=1e-14)
    assert torch.autograd.gradcheck(lambda w: ref_exp(ref, w), (omega,))
    assert torch.autograd.gradcheck(lambda w: ref_exp(ref.float(), w.float()).double(), (omega,),
                                    eps=1e-3, atol=1e-3)  # the numpy float32 path
    centres = (0.03 * torch.randn(10, 3, generator=g, dtype=f64)).requires_grad_(True)
    ij, reach = torch.arange(10), torch.full((5,), 0.07, dtype=f64)
    plain = torch.relu(reach - (centres[:5] - centres[5:]).norm(dim=-1)).square().sum()
    value = float(sphere_overlap(centres, ij, reach).detach())
    assert value == pytest.approx(float(plain.detach()), rel=1e-12)
    assert float(plain.detach()) > 0
    assert torch.autograd.gradcheck(lambda c: sphere_overlap(c, ij, reach), (centres,))
    q, r, t = (torch.randn(5, *s, generator=g, dtype=f64, requires_grad=True) for s in ((4,), (3, 3), (3,)))
    assert torch.autograd.gradcheck(lambda *x: temporal_smoothness(*x, 0.05), (q, r, t))


def test_object_frame_motion_matches_the_plain_path():
    """`ObjectFrameMotion` (numpy, one node) against MotionParams + the object-frame products +
    `smoothness` in torch autograd: values and gradients, and a numerical gradient check."""
    from c2dex_flow.hand.rotation import axis_angle_to_matrix
    from c2dex_flow.retarget.init import smoothness
    from c2dex_flow.retarget.motion import ObjectFrameMotion

    g = torch.Generator().manual_seed(1)
    f64, T = torch.float64, 7
    limits = torch.tensor([[-1.0, 1.0], [0.0, 2.0], [-np.inf, np.inf]], dtype=f64)
    q0 = torch.randn(T, 3, generator=g, dtype=f64).clamp(-0.9, 0.9) + torch.tensor([0.0, 1.0, 0.0], dtype=f64)
    rot_ref = axis_angle_to_matrix(torch.randn(T, 3, generator=g, dtype=f64))
    params = MotionParams(limits, q0, rot_ref, torch.randn(T, 3, generator=g, dtype=f64))
    with torch.no_grad():
        params.x[:, 3:] = 0.3 * torch.randn(T, 6, generator=g, dtype=f64)
        params.x[0, 3:6] = 1e-5  # the exp map's series branch too
    obj_rot = axis_angle_to_matrix(torch.randn(T, 3, generator=g, dtype=f64))
    obj_transl = torch.randn(T, 3, generator=g, dtype=f64)
    motion = ObjectFrameMotion(params, obj_rot, obj_transl)
    weights = [torch.randn(T, 3, generator=g, dtype=f64), torch.randn(T, 3, 3, generator=g, dtype=f64),
               torch.randn(T, 3, generator=g, dtype=f64)]

    def fused():
        q, rot_o, transl_o, smooth = motion()
        return (q, rot_o, transl_o), smooth

    def plain():
        q, rot, transl = params()
        rot_o = obj_rot.transpose(1, 2) @ rot
        transl_o = (obj_rot.transpose(1, 2) @ (transl - obj_transl)[..., None])[..., 0]
        return (q, rot_o, transl_o), smooth_fn(q, rot, transl)

    smooth_fn = lambda q, r, t: smoothness(q, r, t, params.transl_scale)  # noqa: E731
    grads = []
    for fn in (fused, plain):
        params.x.grad = None
        outs, smooth = fn()
        total = sum((o * w).sum() for o, w in zip(outs, weights, strict=True)) + 0.7 * smooth
        total.backward()
        grads.append(params.x.grad.clone())
        if fn is fused:
            values = [o.detach() for o in outs] + [smooth.detach()]
        else:
            for a, b in zip(values, [o.detach() for o in outs] + [smooth.detach()], strict=True):
                assert torch.allclose(a, b, atol=1e-12)
    assert float(values[3]) > 0
    assert torch.allclose(grads[0], grads[1], atol=1e-10)

    def as_function(x):
        with torch.no_grad():
            params.x.copy_(x.detach())
        return _Probe.apply(x, motion)

    class _Probe(torch.autograd.Function):  # routes a gradcheck input through params.x
        @staticmethod
        def forward(ctx, x, m):
            with torch.enable_grad():
                outs = m()
            ctx.outs = outs
            return torch.cat([o.reshape(-1) for o in outs])

        @staticmethod
        def backward(ctx, grad):
            sizes = [o.numel() for o in ctx.outs]
            parts = [gp.reshape(o.shape) for gp, o in zip(grad.split(sizes), ctx.outs, strict=True)]
            params.x.grad = None
            torch.autograd.backward(ctx.outs, parts)
            return params.x.grad.clone(), None

    x = params.x.detach().clone().requires_grad_(True)
    assert torch.autograd.gradcheck(as_function, (x,))


def test_flat_adam_takes_torch_adams_steps():
    from c2dex_flow.retarget.adam import FlatAdam

    g = torch.Generator().manual_seed(4)
    target = torch.randn(5, 4, generator=g, dtype=torch.float64)
    a = torch.zeros(5, 4, dtype=torch.float64, requires_grad=True)
    b = torch.zeros(5, 4, dtype=torch.float64, requires_grad=True)
    ours = FlatAdam(a, lr=0.05, gamma=0.97)
    theirs = torch.optim.Adam([b], lr=0.05)
    sched = torch.optim.lr_scheduler.ExponentialLR(theirs, 0.97)
    for _ in range(25):
        for x, opt in ((a, ours), (b, theirs)):
            opt.zero_grad()
            ((x - target) ** 4).sum().backward()
            opt.step()
        sched.step()
    assert float((a - b).detach().abs().max()) < 1e-12
    assert float((a - target).detach().abs().mean()) < float(target.abs().mean())


@pytest.mark.parametrize("palm", [False, True])
def test_fused_loss_equals_the_weighted_terms(box, palm):
    """The iterations' fused loss and its gradient equal the plain weighted terms, also with
    the palm pad's targets and the fingers asked onto the surface in palm frames (palm)."""
    hand = load_robot_hand("inspire", dtype=torch.float64)
    q, kp = _motion(hand, T=6)
    T = len(q)
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = kp[:, 8] + np.array([0.0, 0.0, -0.015])  # index tip inside the box
    active = np.zeros((T, 5), bool)
    active[:, 1] = True
    active[::2, 0] = palm
    palm_active = np.arange(T) % 3 > 0 if palm else None
    inputs = RetargetInputs(kp, box, poses, active, kp[:, [4, 8, 12, 16, 20]] + 0.003,
                            palm_active=palm_active, palm_targets=kp[:, 0] + 0.02 if palm else None)
    cfg = SolveConfig(lambda_palm=3e4, palm_surface=True) if palm else SolveConfig()
    objective = RetargetObjective(hand, inputs, cfg)
    if palm:   # the palm is one more pad; active fingers of palm frames moved to the surface term
        assert len(objective.pad_index) == 6 and objective.surface_np.sum() == 4 + 2
        assert (objective.active.numpy()[:, -1] == palm_active * 1.5).all()
    from c2dex_flow.hand.rotation import axis_angle_to_matrix
    from c2dex_flow.retarget.motion import ObjectFrameMotion

    rng = np.random.default_rng(0)
    rot = axis_angle_to_matrix(torch.as_tensor(0.05 * rng.normal(size=(T, 3))))
    transl = torch.as_tensor(0.002 * rng.normal(size=(T, 3)))
    params = MotionParams(hand.limits, torch.as_tensor(q), rot, transl)
    motion = ObjectFrameMotion(params, objective.obj_rot, objective.obj_transl)
    for near in (False, True):
        if near:  # select here, then move: the prefilters act on the moved state
            objective.select_near(*[a.detach() for a in params()])
            with torch.no_grad():
                params.x.add_(torch.as_tensor(0.02 * rng.normal(size=params.x.shape)))
        params.x.grad = None
        total, terms = objective(*params())
        assert all(float(terms[k].detach()) > 0 for k in ("contact", "lap", "pene", "smooth"))
        assert (float(terms["surface"].detach()) > 0) == palm
        total.backward()
        plain = params.x.grad.clone()
        params.x.grad = None
        fused = objective.loss(motion)
        fused.backward()
        assert float(fused.detach()) == pytest.approx(float(total.detach()), rel=1e-10)
        assert torch.allclose(params.x.grad, plain, rtol=1e-8, atol=1e-10)


def test_self_collision_prefilter_is_exact(box):
    """Between refreshes the self-collision term skips candidate pairs whose frame's spheres
    moved less than the pair's slack: the same value and gradient as checking every candidate."""
    from c2dex_flow.retarget.fused import add_pairs, self_overlap_np, sphere_overlap, squared_motion

    hand = load_robot_hand("inspire", dtype=torch.float64)
    g = torch.Generator().manual_seed(3)
    T = 8
    lo, hi = hand.limits[:, 0], hand.limits[:, 1]
    qa = lo + (hi - lo) * torch.rand(T, len(lo), generator=g, dtype=torch.float64)
    qb = (qa + 0.3 * torch.randn(T, len(lo), generator=g, dtype=torch.float64)).clamp(lo, hi)
    qb[5:] = qa[5:]  # three frames stay where they were selected
    kp = hand.keypoints(qa).positions.numpy()
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = [1.0, 0.0, 0.0]  # the object far away: only self-collision
    inputs = RetargetInputs(kp, box, poses, np.zeros((T, 5), bool), np.zeros((T, 5, 3)))
    objective = RetargetObjective(hand, inputs, SolveConfig())
    rot, transl = torch.eye(3, dtype=torch.float64).expand(T, 3, 3), torch.zeros(T, 3, dtype=torch.float64)
    objective.select_near(qa, rot, transl)
    centres = objective.points_in_object(qb, rot, transl)[2].reshape(-1, 3).detach().requires_grad_(True)
    ref = objective.self_ref  # the candidates: pairs within `near_band` of touching at qa
    pairs = torch.as_tensor(np.concatenate([ref.i, ref.j]))
    full = sphere_overlap(centres, pairs, torch.as_tensor(ref.reach))  # every candidate, autograd
    moved2 = squared_motion(centres.detach().numpy(), objective.centres_ref)
    value, i, j, grad_i = self_overlap_np(centres.detach().numpy(), ref, moved2)
    assert float(full.detach()) > 0
    assert value == pytest.approx(float(full.detach()), rel=1e-12)
    (g_full,) = torch.autograd.grad(full, centres)
    g_fast = np.zeros_like(centres.detach().numpy())
    add_pairs(g_fast, i, j, grad_i)
    assert np.allclose(g_fast, g_full.numpy())
    moved = np.sqrt(moved2).reshape(T, -1).max(1)
    checked = int((ref.slack < moved[ref.frame]).sum())
    assert 0 < checked < len(ref.i)  # the prefilter skipped some candidates and checked some


def test_penetration_prefilter_is_exact(box):
    """Between refreshes the penetration term queries only near spheres that moved farther
    than their clearance: the same value and gradient as querying every near sphere."""
    from c2dex_flow.retarget.fused import penetration_np, squared_motion

    hand = load_robot_hand("inspire", dtype=torch.float64)
    q, kp = _motion(hand, T=5)
    T = len(q)
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = kp[:, 8] + np.array([0.0, 0.0, -0.012])  # fingers at and in the box
    inputs = RetargetInputs(kp, box, poses, np.zeros((T, 5), bool), np.zeros((T, 5, 3)))
    objective = RetargetObjective(hand, inputs, SolveConfig())
    rot, transl = torch.eye(3, dtype=torch.float64).expand(T, 3, 3), torch.zeros(T, 3, dtype=torch.float64)
    qa = torch.as_tensor(q)
    objective.select_near(qa, rot, transl)
    at_a = objective.points_in_object(qa, rot, transl)[2].reshape(-1, 3)
    band = hand.sphere_radii.repeat(T) + objective.cfg.pene_margin + objective.cfg.near_band
    every = torch.nonzero(box.sdf(at_a) < band).flatten()  # the SDF of every sphere, no box test
    assert torch.equal(objective.near, every) and 0 < len(every) < len(at_a)
    moved = (qa + 0.05 * torch.randn(qa.shape, generator=torch.Generator().manual_seed(5),
                                     dtype=torch.float64)).clamp(hand.limits[:, 0], hand.limits[:, 1])
    centres = objective.points_in_object(moved, rot, transl)[2].reshape(-1, 3).detach().requires_grad_(True)
    full = objective._pene(centres)  # every near sphere, torch autograd
    ref = objective.pene_ref
    moved2 = squared_motion(centres.detach().numpy(), objective.centres_ref)
    value, index, grad = penetration_np(centres.detach().numpy(), ref, moved2)
    assert float(full.detach()) > 0
    assert value == pytest.approx(float(full.detach()), rel=1e-9)
    (g_full,) = torch.autograd.grad(full, centres)
    g_fast = np.zeros_like(centres.detach().numpy())
    g_fast[index] = grad
    assert np.allclose(g_fast, g_full.numpy(), atol=1e-12)
    queried = int((ref.clearance < np.sqrt(moved2[ref.near])).sum())
    assert 0 < queried < len(ref.near)  # the prefilter skipped some and queried some

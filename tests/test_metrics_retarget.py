"""Retargeting metrics on configurations with known answers (docs/metrics.md, Retargeting)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.io.robot_traj import RobotTrajectory
from c2dex_flow.metrics.retarget import contact_metrics, gt_finger_contacts, human_metrics, retarget_metrics
from c2dex_flow.robot import load_robot_hand

QUAD = Path(__file__).parent / "fixtures" / "quad_hand" / "quad_hand.yaml"


@pytest.fixture(scope="module")
def box():
    return ObjectModel.from_trimesh(trimesh.creation.box((0.04, 0.04, 0.04)), name="box")


def _rest(hand, T=2):
    q = hand.rest_pose().expand(T, -1).double().numpy()
    full = hand.expand(torch.as_tensor(q, dtype=hand.limits.dtype)).double().numpy()
    return RobotTrajectory(hand.ref, hand.side, hand.full_joint_names, hand.joint_names, full,
                           np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), np.zeros((T, 5), bool))


def test_gt_finger_contacts_average_the_finger_vertices():
    vertex_finger = np.array([1, 1, 2, -1])
    contact = np.array([[True, True, False, True], [False, False, True, False]])
    verts = np.arange(24, dtype=float).reshape(2, 4, 3)
    mask, point = gt_finger_contacts(contact, verts, vertex_finger)
    assert mask.tolist() == [[False, True, False, False, False], [False, False, True, False, False]]
    assert np.allclose(point[0, 1], verts[0, :2].mean(0)) and np.allclose(point[1, 2], verts[1, 2])


def _one_sphere(box, centre, radius=0.005, contact=(-0.02, 0.0, 0.0)):
    """The index finger as one sphere, one true index contact at `contact` (the box's −x face)."""
    T = 1
    centres = np.asarray(centre, float).reshape(1, 1, 3)
    with torch.no_grad():
        sdf = box.sdf(torch.as_tensor(centres.reshape(-1, 3), dtype=torch.float32)).double().numpy()
    sdf = sdf.reshape(1, 1)
    mask = np.zeros((T, 5), bool)
    mask[:, 1] = True
    point = np.zeros((T, 5, 3))
    point[:, 1] = contact
    per_finger = [np.zeros(0, int), np.array([0]), np.zeros(0, int), np.zeros(0, int), np.zeros(0, int)]
    return contact_metrics(centres, np.array([radius]), sdf, per_finger, box, np.eye(4)[None], mask, point)


def test_alignment_is_the_angle_between_object_normals_at_the_two_contacts(box):
    """E_align compares the object's normal at the finger's contact with the one at the true
    contact: same face 0°, the top face 90°, the opposite face 180°."""
    m = _one_sphere(box, [-0.025, 0.0, 0.0])            # resting on the −x face, on the contact
    assert m.e_prec_mm < 1e-6 and m.e_align_deg < 2.0 and m.d_pen_max_mm < 0.5
    assert m.contact_recall == 1.0 and m.contact_precision == 1.0
    m = _one_sphere(box, [-0.025, 0.01, 0.0])           # same face, 1 cm aside
    assert m.e_prec_mm == pytest.approx(1e3 * np.hypot(0.005, 0.01) - 5.0, abs=0.01)
    assert m.e_align_deg < 2.0
    m = _one_sphere(box, [0.0, 0.0, 0.025])             # on the top face
    assert m.e_align_deg == pytest.approx(90.0, abs=3.0)
    m = _one_sphere(box, [0.025, 0.0, 0.0])             # on the opposite face
    assert m.e_align_deg == pytest.approx(180.0, abs=3.0)
    assert m.e_prec_mm == pytest.approx(45.0 - 5.0, abs=0.5)
    m = _one_sphere(box, [-0.022, 0.0, 0.0])            # 3 mm into the box
    assert m.d_pen_max_mm == pytest.approx(3.0, abs=0.5)


def test_the_true_human_hand_scores_zero_on_a_hand_made_contact(box):
    """A fingertip patch pressed 1 mm into the −x face: the human row's E_prec ≈ 0, E_align ≈ 0,
    D_pen^max 1 mm, recall 1."""
    y, z = np.meshgrid(np.linspace(-0.004, 0.004, 5), np.linspace(-0.004, 0.004, 5))
    patch = np.stack([np.full(y.size, -0.019), y.ravel(), z.ravel()], -1)   # 1 mm inside
    away = patch + [-0.012, 0.0, 0.0]                                       # the finger's back
    vertices = np.concatenate([patch, away])[None]                          # (1, 50, 3)
    vertex_finger = np.full(50, 1)
    vertex_finger[25:] = -1                                                 # palm: not a finger
    contact = np.zeros((1, 50), bool)
    contact[0, :25] = True
    mask, point = gt_finger_contacts(contact, vertices, vertex_finger)
    m = human_metrics(vertices, vertex_finger, box, np.eye(4)[None], mask, point)
    assert m.e_prec_mm < 1e-6 and m.e_align_deg < 10.0 and m.d_pen_max_mm == pytest.approx(1.0, abs=0.3)
    assert m.n_contacts == 1 and m.contact_recall == 1.0 and m.missing == 0


def test_robot_spheres_are_the_robot_rows_contact_geometry(box):
    hand = load_robot_hand("inspire", dtype=torch.float64)
    traj = _rest(hand)
    pads = hand.pads(torch.as_tensor(traj.q))
    k = hand.pad_names.index("index")
    T = 2
    mask = np.zeros((T, 5), bool)
    mask[:, 1] = True
    point = np.zeros((T, 5, 3))
    spheres = hand.collision_spheres(torch.as_tensor(traj.q))
    s = int((spheres.centres[0] - pads.positions[0, k]).norm(dim=-1).argmin())  # under the pad
    out = pads.normals[:, k].numpy()
    point[:, 1] = spheres.centres[:, s].numpy() + float(spheres.radii[s]) * out  # on its surface
    tip = hand.tip_positions(torch.as_tensor(traj.q))[0, 1].numpy()
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = tip + np.array([-0.03, 0.0, 0.0])  # far from the hand: no penetration
    m = retarget_metrics(hand, traj, box, poses, mask, point)
    assert m.e_prec_mm < 1e-6 and m.d_pen_max_mm == 0.0 and m.n_contacts == 2 and m.missing == 0
    point[:, 1] += 0.01 * out  # 1 cm off the finger surface
    m = retarget_metrics(hand, traj, box, poses, mask, point)
    assert m.e_prec_mm == pytest.approx(10.0, abs=1.0)
    # the box's −x face moved 6 mm behind the proxy sphere reaching furthest along +x
    reach = spheres.centres[0, :, 0] + spheres.radii
    s = int(reach.argmax())
    face = float(reach[s]) - 0.006
    poses[:, :3, 3] = [face + 0.02, float(spheres.centres[0, s, 1]), float(spheres.centres[0, s, 2])]
    m = retarget_metrics(hand, traj, box, poses, mask, point)
    assert m.d_pen_max_mm == pytest.approx(6.0, abs=1.0)


def test_fingers_the_robot_lacks_are_counted_missing(box):
    hand = load_robot_hand(QUAD, dtype=torch.float64)
    traj = _rest(hand)
    mask = np.zeros((2, 5), bool)
    mask[:, 4] = True
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[:, :3, 3] = [0.5, 0, 0]
    m = retarget_metrics(hand, traj, box, poses, mask, np.zeros((2, 5, 3)))
    assert m.missing == 2 and m.n_contacts == 0 and np.isnan(m.e_prec_mm)

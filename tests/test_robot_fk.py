"""Torch FK: shapes, batching, dtype, gradients against finite differences, collision API."""

from __future__ import annotations

import pytest
import torch

from c2dex_flow.robot import load_robot_hand


@pytest.fixture(scope="module", params=["inspire", "shadow"])
def hand(request):
    return load_robot_hand(request.param, dtype=torch.float64)


def _random_q(hand, *shape, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.limits[:, 0].to(dtype), hand.limits[:, 1].to(dtype)
    return lo + torch.rand(*shape, len(lo), generator=g, dtype=dtype) * (hi - lo)


def test_shapes_and_batching(hand):
    n, n_links = len(hand.joint_names), len(hand.link_names)
    q = _random_q(hand, 2, 3)
    assert hand.fk(q).shape == (2, 3, n_links, 4, 4)
    assert hand.fk(q).dtype == torch.float64
    assert hand.expand(q).shape == (2, 3, len(hand.full_joint_names))
    kp = hand.keypoints(q)
    assert kp.positions.shape == (2, 3, 21, 3) and kp.mask.shape == (21,)
    assert hand.tip_positions(q).shape == (2, 3, 5, 3)
    spheres = hand.collision_spheres(q)
    assert spheres.centres.shape[:2] == (2, 3) and spheres.radii.ndim == 1
    caps = hand.collision_capsules(q)
    assert caps.p0.shape == caps.p1.shape and caps.p0.shape[-2] == len(caps.radii)
    assert hand.self_penetration(q).shape == (2, 3, len(hand.self_collision_pairs))
    assert hand.pads(q).positions.shape == (2, 3, len(hand.pad_names), 3)
    poses = hand.fk_dict(q[0, 0])
    assert set(poses) == set(hand.link_names) and poses[hand.link_names[0]].shape == (4, 4)
    # batched equals one at a time; float32 close to float64
    single = torch.stack([hand.keypoints(q[1, k]).positions for k in range(3)])
    assert torch.allclose(single, kp.positions[1], atol=1e-12)
    n_act = n
    assert hand.limits.shape == (n_act, 2)


def test_poses_are_rigid(hand):
    rot = hand.fk(_random_q(hand, 8))[..., :3, :3]
    eye = torch.eye(3, dtype=rot.dtype)
    assert torch.allclose(rot @ rot.transpose(-1, -2), eye.expand_as(rot), atol=1e-10)
    assert torch.allclose(torch.linalg.det(rot), torch.ones((), dtype=rot.dtype))


def test_keypoint_gradients_match_finite_differences(hand):
    q = _random_q(hand, 2).requires_grad_()
    torch.autograd.gradcheck(lambda x: hand.keypoints(x).positions, (q,), eps=1e-6, atol=1e-6,
                             fast_mode=True)
    torch.autograd.gradcheck(lambda x: hand.pads(x).normals, (q,), eps=1e-6, atol=1e-6,
                             fast_mode=True)


def test_sphere_gradients_match_finite_differences(hand):
    q = _random_q(hand, 1, seed=3).requires_grad_()
    torch.autograd.gradcheck(lambda x: hand.collision_spheres(x).centres, (q,), eps=1e-6,
                             atol=1e-6, fast_mode=True)


def test_self_penetration_is_differentiable():
    hand = load_robot_hand("inspire", dtype=torch.float64)
    # thumb opposed and flexed, index flexed: thumb and index overlap
    q = torch.tensor([1.308, 0.6, 1.2, 0.0, 0.0, 0.0], dtype=torch.float64, requires_grad=True)
    pen = hand.self_penetration(q)
    assert float(pen.detach().max()) > 0
    pen.sum().backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_rest_pose_inside_limits(hand):
    rest = hand.rest_pose()
    assert torch.all(rest >= hand.limits[:, 0]) and torch.all(rest <= hand.limits[:, 1])


def test_float32_storage_close_to_float64(hand):
    q = _random_q(hand, 4)
    h32 = load_robot_hand(hand.spec.name.split("_")[0])
    assert h32.limits.dtype == torch.float32
    out = h32.keypoints(q.float()).positions
    assert out.dtype == torch.float32
    assert torch.allclose(out.double(), hand.keypoints(q).positions, atol=1e-6)


def test_tip_jacobian_matches_central_differences():
    hand = load_robot_hand("inspire", dtype=torch.float64)
    q = torch.tensor([0.7, 0.3, 0.9, 0.4, 1.1, 0.2], dtype=torch.float64)
    jac = torch.autograd.functional.jacobian(hand.tip_positions, q)  # (5, 3, 6)
    eps = 1e-6
    for k in range(6):
        dq = torch.zeros(6, dtype=torch.float64)
        dq[k] = eps
        fd = (hand.tip_positions(q + dq) - hand.tip_positions(q - dq)) / (2 * eps)
        assert torch.allclose(jac[..., k], fd, atol=1e-8)
    assert jac.abs().sum() > 0.1  # the tips do move

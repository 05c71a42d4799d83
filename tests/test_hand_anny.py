"""The anny hand behind the MANO-layout interface: shapes, size, flat pose, mirroring, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from c2dex_flow.hand import FINGER_JOINTS, FINGERS, KEYPOINT_NAMES, load_human_hand
from c2dex_flow.hand.rotation import axis_angle_to_matrix

TIPS = (4, 8, 12, 16, 20)
MIRROR = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)


@pytest.fixture(scope="module")
def right():
    return load_human_hand("anny", dtype=torch.float64)


@pytest.fixture(scope="module")
def left():
    return load_human_hand("anny", side="left", dtype=torch.float64)


def _pose(frames: int = 1) -> torch.Tensor:
    return torch.zeros(frames, 45, dtype=torch.float64)


def _flex(joint: int, angle: float, axis: int = 2) -> torch.Tensor:
    pose = _pose()
    pose[0, 3 * (joint - 1) + axis] = angle
    return pose


def test_outputs_are_shaped_and_finite(right):
    gen = torch.Generator().manual_seed(0)
    out = right(0.3 * torch.randn(4, 45, generator=gen, dtype=torch.float64), None,
                torch.randn(4, 3, generator=gen, dtype=torch.float64),
                torch.randn(4, 3, generator=gen, dtype=torch.float64))  # fmt: skip
    v = right.num_vertices
    assert out.vertices.shape == (4, v, 3) and out.normals.shape == (4, v, 3)
    assert out.keypoints.shape == (4, 21, 3) and out.joints.shape == (4, 16, 3)
    assert out.faces.shape[1] == 3 and int(out.faces.max()) < v
    for x in (out.vertices, out.normals, out.keypoints):
        assert torch.isfinite(x).all()
    torch.testing.assert_close(out.normals.norm(dim=-1), torch.ones(4, v, dtype=torch.float64))
    assert len(KEYPOINT_NAMES) == 21 and KEYPOINT_NAMES[4] == "thumb_tip"


def test_plausible_size_and_outward_normals(right):
    out = right(_pose())
    kp = out.keypoints[0]
    length = float((kp[12] - kp[0]).norm())
    assert 0.15 < length < 0.22
    v, n = out.vertices[0], out.normals[0]
    assert float(((v - v.mean(0)) * n).sum(-1).gt(0).double().mean()) > 0.6
    # MANO axes: fingers along -x, thumb on +z, palm facing -y
    assert float(kp[12, 0] - kp[0, 0]) < -0.15
    assert float(kp[4, 2]) > float(kp[20, 2])


def test_flat_pose_has_straight_fingers(right):
    kp = right(_pose()).keypoints[0]
    for k in range(5):
        chain = kp[1 + 4 * k : 5 + 4 * k]
        bones = chain[1:] - chain[:-1]
        bones = bones / bones.norm(dim=-1, keepdim=True)
        cos = (bones[1:] * bones[:-1]).sum(-1)
        assert float(cos.min()) > np.cos(np.deg2rad(1.0)), FINGERS[k]


@pytest.mark.parametrize("finger", FINGERS)
def test_flexing_a_joint_moves_only_that_finger(right, finger):
    rest = right(_pose()).keypoints[0, list(TIPS)]
    for joint in FINGER_JOINTS[finger]:
        axis = 1 if finger == "thumb" else 2
        moved = right(_flex(joint, 0.8, axis)).keypoints[0, list(TIPS)]
        shift = (moved - rest).norm(dim=-1)
        k = FINGERS.index(finger)
        assert float(shift[k]) > 0.005
        assert float(torch.cat((shift[:k], shift[k + 1 :])).max()) < 1e-9


def test_positive_flexion_closes_fingers_toward_the_palm(right, left):
    for hand, sign in ((right, 1.0), (left, -1.0)):
        rest = hand(_pose()).keypoints[0, 8]
        bent = hand(_flex(1, sign * 0.8)).keypoints[0, 8]  # index1 about z
        assert float(bent[1] - rest[1]) < -0.02  # toward the palm (-y)


def test_left_hand_is_the_mirror_image(right, left):
    gen = torch.Generator().manual_seed(1)
    pose = 0.4 * torch.randn(3, 15, 3, generator=gen, dtype=torch.float64)
    grot = torch.randn(3, 3, generator=gen, dtype=torch.float64)
    transl = torch.randn(3, 3, generator=gen, dtype=torch.float64)
    shape = torch.randn(10, generator=gen, dtype=torch.float64)
    flip = torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64)  # M R(a) M = R(a * flip)
    r = right(pose, shape, grot, transl)
    l_out = left(pose * flip, shape, grot * flip, transl * MIRROR)
    torch.testing.assert_close(l_out.vertices, r.vertices * MIRROR)
    torch.testing.assert_close(l_out.keypoints, r.keypoints * MIRROR)
    torch.testing.assert_close(l_out.normals, r.normals * MIRROR)
    assert float(left(_pose()).keypoints[0, 12, 0]) > 0.0  # left fingers along +x


def test_global_rotation_turns_about_the_wrist(right):
    rest_wrist = right(_pose()).keypoints[0, 0]
    transl = torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64)
    out = right(_pose(), None, torch.tensor([[0.3, -1.0, 2.0]], dtype=torch.float64), transl)
    torch.testing.assert_close(out.keypoints[0, 0], rest_wrist + transl)


def test_shape_slots_change_the_hand(right):
    def length(shape):
        kp = right(_pose(), shape).keypoints[0]
        return float((kp[12] - kp[0]).norm())

    big, small = torch.zeros(10), torch.zeros(10)
    big[0], small[0] = 3.0, -3.0
    assert length(big) > length(torch.zeros(10)) > length(small)
    long_fingers = torch.zeros(10)
    long_fingers[1] = 3.0
    assert length(long_fingers) > length(torch.zeros(10))


def test_vertex_sets(right):
    out = right(_pose())
    v, n, kp = out.vertices[0], out.normals[0], out.keypoints[0]
    names = [f"{f}_pad" for f in FINGERS] + ["palm"]
    assert set(names) <= set(right.vertex_sets)
    seen: set[int] = set()
    for name in names:
        idx = right.vertex_sets[name]
        assert idx.dtype == np.int64 and len(idx) >= 10, name
        assert not seen & set(idx.tolist()), name
        seen |= set(idx.tolist())
    starts, ends = kp[[t - 1 for t in TIPS]], kp[list(TIPS)]  # distal bones, DIP -> tip
    for k, finger in enumerate(FINGERS):
        pads = v[right.vertex_sets[f"{finger}_pad"]]
        nearest_bone = _segment_distance(pads, starts, ends).argmin(1)
        assert bool((nearest_bone == k).all()), finger
    palm_normals = n[right.vertex_sets["palm"]]
    assert float(palm_normals[:, 1].mean()) < -0.8  # facing -y, out of the palm


def _segment_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(N, 3) points, (K, 3) segment ends -> (N, K) distances."""
    ab = b - a
    t = (((p[:, None] - a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)).clamp(0, 1)
    return (p[:, None] - (a[None] + t[..., None] * ab[None])).norm(dim=-1)


def test_gradients_match_finite_differences(right):
    gen = torch.Generator().manual_seed(2)
    pose = (0.4 * torch.randn(2, 45, generator=gen, dtype=torch.float64)).requires_grad_()
    grot = torch.randn(2, 3, generator=gen, dtype=torch.float64).requires_grad_()
    transl = torch.randn(2, 3, generator=gen, dtype=torch.float64).requires_grad_()

    def f(p, r, t):
        out = right(p, None, r, t)
        return out.keypoints, out.vertices[:, ::41], out.normals[:, ::67]

    assert torch.autograd.gradcheck(f, (pose, grot, transl), fast_mode=True)


def test_shape_gradient_is_finite(right):
    shape = torch.full((10,), 0.5, dtype=torch.float64, requires_grad=True)
    out = right(_pose(), shape)
    out.keypoints[0, 12].sum().backward()
    assert torch.isfinite(shape.grad).all() and float(shape.grad.abs().sum()) > 0


def test_bad_requests_get_clear_errors():
    with pytest.raises(ValueError, match="unknown hand model 'smpl'"):
        load_human_hand("smpl")
    with pytest.raises(ValueError, match="side must be 'right' or 'left'"):
        load_human_hand("anny", side="up")
    with pytest.raises(TypeError, match="no option 'model_dir'"):
        load_human_hand("anny", model_dir="/x")


def test_input_forms_agree(right):
    gen = torch.Generator().manual_seed(3)
    pose = 0.3 * torch.randn(15, 3, generator=gen, dtype=torch.float64)
    aa = torch.randn(3, generator=gen, dtype=torch.float64)
    a = right(pose, None, aa[None], torch.ones(3))
    b = right(pose.reshape(1, 45), torch.zeros(1, 10), axis_angle_to_matrix(aa)[None], [1, 1, 1])
    torch.testing.assert_close(a.vertices, b.vertices)
    with pytest.raises(ValueError, match="pose needs 45 values per frame"):
        right(torch.zeros(2, 44))
    with pytest.raises(ValueError, match="shape needs"):
        right(_pose(), torch.zeros(9))

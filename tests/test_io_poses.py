"""Rigid-pose helpers: 4x4 <-> (R, t), named-order quaternions, rotation checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from c2dex_flow.io.poses import (
    invert_pose,
    is_rotation,
    matrix_to_quat_wxyz,
    matrix_to_quat_xyzw,
    pose_matrix,
    project_to_rotation,
    quat_wxyz_to_matrix,
    quat_xyzw_to_matrix,
    rotation_defect,
    split_pose,
    transform_points,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)


def test_pose_matrix_split_and_invert():
    rng = np.random.default_rng(0)
    R = Rotation.random(5, random_state=1).as_matrix()
    t = rng.normal(size=(5, 3))
    T = pose_matrix(R, t)
    assert T.shape == (5, 4, 4)
    np.testing.assert_array_equal(T[:, 3], np.tile([0, 0, 0, 1.0], (5, 1)))
    R2, t2 = split_pose(T)
    np.testing.assert_array_equal(R2, R)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_allclose(invert_pose(T) @ T, np.broadcast_to(np.eye(4), (5, 4, 4)), atol=1e-12)
    p = rng.normal(size=(7, 3))
    np.testing.assert_allclose(transform_points(R[0], t[0], p), (T[0] @ np.c_[p, np.ones(7)].T).T[:, :3])


def test_quaternion_orders_match_scipy():
    q_xyzw = Rotation.random(8, random_state=2).as_quat()
    q_wxyz = xyzw_to_wxyz(q_xyzw)
    np.testing.assert_array_equal(q_wxyz[:, 0], q_xyzw[:, 3])
    np.testing.assert_array_equal(wxyz_to_xyzw(q_wxyz), q_xyzw)
    expected = Rotation.from_quat(q_xyzw).as_matrix()
    np.testing.assert_allclose(quat_xyzw_to_matrix(q_xyzw), expected, atol=1e-12)
    np.testing.assert_allclose(quat_wxyz_to_matrix(q_wxyz), expected, atol=1e-12)
    back = matrix_to_quat_wxyz(expected)
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.abs(np.sum(back * q_wxyz, axis=1)), 1.0, atol=1e-12)  # same up to sign
    np.testing.assert_allclose(quat_xyzw_to_matrix(matrix_to_quat_xyzw(expected)), expected, atol=1e-12)


def test_quaternion_hand_example_90deg_about_z():
    c = np.cos(np.pi / 4)
    R = quat_wxyz_to_matrix([c, 0.0, 0.0, c])
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)  # x -> y: rotates column vectors
    np.testing.assert_allclose(quat_wxyz_to_matrix([2 * c, 0, 0, 2 * c]), R, atol=1e-15)  # normalised
    with pytest.raises(ValueError):
        quat_wxyz_to_matrix([0, 0, 0, 0])


def test_rotation_checks():
    R = Rotation.random(3, random_state=3).as_matrix()
    assert is_rotation(R).all()
    bad = R.copy()
    bad[1] *= 1.1
    ortho, det = rotation_defect(bad)
    assert ortho[1] > 0.2 and abs(det[1] - 1.331) < 1e-9
    assert is_rotation(bad).tolist() == [True, False, True]
    assert not is_rotation(-np.eye(3))  # a reflection is orthonormal but det = -1
    np.testing.assert_allclose(project_to_rotation(bad), R, atol=1e-12)

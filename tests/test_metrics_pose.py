"""Pose metrics on cases with known answers."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from c2dex_flow.metrics.pose import (
    along_ray_error,
    mpjpe,
    object_relative_depth_error,
    pa_mpjpe,
    root_relative_mpjpe,
    rotation_angle,
    translation_error,
)


def test_mpjpe_variants():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(5, 21, 3))
    shifted = gt + np.array([0.0, 0.0, 0.01])
    assert abs(mpjpe(shifted, gt) - 0.01) < 1e-12
    assert root_relative_mpjpe(shifted, gt) < 1e-12
    R = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    similar = 1.3 * gt @ R.T + 0.2
    assert pa_mpjpe(similar, gt) < 1e-9 and mpjpe(similar, gt) > 0.1
    noisy = gt + rng.normal(scale=0.01, size=gt.shape)
    assert pa_mpjpe(noisy, gt) < mpjpe(noisy, gt)


def test_rotation_and_translation_errors():
    R1 = Rotation.from_rotvec([0, 0, 0.4]).as_matrix()
    assert abs(rotation_angle(R1, np.eye(3)) - 0.4) < 1e-9
    assert abs(rotation_angle(np.eye(3), np.eye(3))) < 1e-7
    np.testing.assert_allclose(translation_error(np.ones((2, 3)), np.zeros((2, 3))), [3 ** 0.5] * 2)


def test_object_relative_depth_error_is_the_hands_depth_relative_to_its_object():
    """A hand and object moved together along the camera ray score 0; the hand alone moved 2 cm
    along the ray scores 2 cm, moved 2 cm across it ≈ 0; the object alone moved along the ray
    scores the same as the hand moved the other way; a rotated object carries the hand with it."""
    rng = np.random.default_rng(1)
    T = 6
    true_kp = rng.normal(scale=0.03, size=(T, 21, 3)) + np.array([0.0, 0.0, 0.6])
    centres = np.zeros((T, 3))
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.5, size=(T, 3))).as_matrix()
    poses[:, :3, 3] = true_kp[:, 0] + np.array([0.0, 0.03, 0.0])
    ray = true_kp[:, 0] / np.linalg.norm(true_kp[:, 0], axis=1, keepdims=True)
    side = np.cross(ray, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)

    def score(kp, obj):
        return object_relative_depth_error(kp, obj, true_kp, poses, centres)

    assert score(true_kp, poses) < 1e-12
    both = poses.copy()
    both[:, :3, 3] += 0.05 * ray
    assert score(true_kp + 0.05 * ray[:, None], both) < 1e-12
    assert abs(score(true_kp + 0.02 * ray[:, None], poses) - 0.02) < 1e-9
    assert score(true_kp + 0.02 * side[:, None], poses) < 1e-9
    assert abs(score(true_kp, both) - 0.05) < 1e-9
    turned = poses.copy()
    R = Rotation.from_rotvec([0.0, 0.0, 0.7]).as_matrix()
    turned[:, :3, :3] = R @ poses[:, :3, :3]
    turned[:, :3, 3] = poses[:, :3, 3] @ R.T
    assert score(true_kp @ R.T, turned) < 1e-9


def test_along_ray_error_is_the_depth_part_of_a_points_error():
    """|offset·u| averaged over frames: a step along the ray scores its length (either sign), a
    step across it scores 0."""
    T = 4
    centres = np.tile([0.1, -0.2, 0.0], (T, 1))
    true = np.tile([0.0, 0.0, 0.6], (T, 1)) + np.arange(T)[:, None] * 0.01
    ray = (true - centres) / np.linalg.norm(true - centres, axis=1, keepdims=True)
    side = np.cross(ray, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    signs = np.array([1.0, -1.0, 1.0, -1.0])[:, None]
    assert along_ray_error(true + 0.02 * signs * ray, true, true, centres) == pytest.approx(0.02)
    assert along_ray_error(true + 0.05 * side, true, true, centres) < 1e-12
    assert along_ray_error(true, true, true, centres) == 0.0

"""Pose metrics on cases with known answers."""

import numpy as np
from scipy.spatial.transform import Rotation

from c2dex_flow.metrics.pose import mpjpe, pa_mpjpe, root_relative_mpjpe, rotation_angle, translation_error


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

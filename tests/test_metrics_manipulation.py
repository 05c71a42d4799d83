"""Manipulation metrics (docs/metrics.md, "Execution"): lifted, carried %, contact frames, peak
force and the pre-grasp shift, on hand-made trajectories with known answers; the static row."""

from __future__ import annotations

import numpy as np
import pytest

from c2dex_flow.metrics.execution import (
    execution_metrics,
    manipulation_metrics,
    rise,
    static_trajectory,
)

T = 40
G = np.array([0.0, 0.0, -2.0])   # any length: only the direction counts


def _truth():
    """Rest 10 frames, a 10 cm lift with a 20 cm carry along x over 20 frames, then hold."""
    s = np.clip((np.arange(T) - 10) / 20, 0, 1)
    t = np.zeros((T, 3))
    t[:, 0], t[:, 2] = 0.20 * s, 0.10 * s
    held = np.arange(T) >= 10
    return np.tile(np.eye(3), (T, 1, 1)), t, held


def test_static_row_is_the_closed_form():
    rot, t, held = _truth()
    R0, t0 = static_trajectory(rot, t)
    assert (t0 == t[0]).all() and (R0 == rot[0]).all()
    m = execution_metrics(R0, t0, rot, t)
    # ‖t − t0‖ = √(0.2² + 0.1²) s per frame, mean over frames
    s = np.clip((np.arange(T) - 10) / 20, 0, 1)
    assert m.ate_pos_m == pytest.approx(np.hypot(0.2, 0.1) * s.mean()) and m.ate_rot_rad == 0.0
    manip = manipulation_metrics(R0, t0, rot, t, G, held)
    assert manip.lifted == 0.0 and manip.peak_rise_m == 0.0 and manip.true_peak_rise_m == pytest.approx(0.1)
    # held frames within 3 cm of the truth: √0.05 s ≤ 0.03 → s ≤ 0.134 → frames 10, 11, 12 of 30
    assert manip.carried_pct == pytest.approx(100 * 3 / 30)
    assert manip.contact_frames == 0 and manip.peak_force_n == 0.0 and manip.pre_grasp_shift_cm == 0.0


def test_a_carried_execution_scores_lifted_and_carried():
    rot, t, held = _truth()
    ex = t + np.array([0.005, -0.004, -0.01])   # 1 cm low, 6.4 mm off laterally: within 3 cm
    force = np.where(held, 6.0, 0.0)
    manip = manipulation_metrics(rot, ex, rot, t, G, held, force, (force > 0).astype(int) * 3)
    assert manip.lifted == 1.0 and manip.carried_pct == pytest.approx(100.0)
    assert manip.contact_frames == 30 and manip.peak_force_n == 6.0 and manip.pre_grasp_shift_cm < 1e-9


def test_half_the_rise_is_the_lift_threshold_and_a_turn_is_not_carried():
    rot, t, held = _truth()
    low = t.copy()
    low[:, 2] *= 0.49
    assert manipulation_metrics(rot, low, rot, t, G, held).lifted == 0.0
    low[:, 2] = t[:, 2] * 0.51
    assert manipulation_metrics(rot, low, rot, t, G, held).lifted == 1.0
    a = np.radians(35.0)   # past the 30° criterion on every held frame
    turned = np.tile(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]), (T, 1, 1))
    assert manipulation_metrics(turned, t, rot, t, G, held).carried_pct == 0.0


def test_an_approach_that_pushes_the_object_5_cm_is_measured():
    rot, t, held = _truth()
    pushed = t.copy()
    pushed[4:11, 1] = np.linspace(0.0, 0.05, 7)   # knocked sideways during the approach
    pushed[11:] += [0.0, 0.05, 0.0]
    manip = manipulation_metrics(rot, pushed, rot, t, G, held)
    assert manip.pre_grasp_shift_cm == pytest.approx(5.0)


def test_a_truth_without_lift_or_held_frames_gives_nan_not_a_score():
    rot, t, held = _truth()
    flat = t.copy()
    flat[:, 2] = 0.0   # slid along the table
    m = manipulation_metrics(rot, flat, rot, flat, G, held)
    assert np.isnan(m.lifted) and m.carried_pct == pytest.approx(100.0)
    none = manipulation_metrics(rot, t, rot, t, G, np.zeros(T, bool))
    assert np.isnan(none.carried_pct) and np.isnan(none.pre_grasp_shift_cm) and none.lifted == 1.0


def test_a_diverged_execution_is_neither_lifted_nor_carried():
    rot, t, held = _truth()
    ex = t.copy()
    ex[20:] = np.nan
    manip = manipulation_metrics(rot, ex, rot, t, G, held)
    assert manip.lifted == 0.0 and manip.carried_pct == pytest.approx(100 * 10 / 30)
    all_nan = np.full_like(t, np.nan)
    assert manipulation_metrics(rot, all_nan, rot, t, G, held).lifted == 0.0


def test_rise_is_against_gravity_and_inputs_are_checked():
    t = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.3, 0, 0.5]])
    np.testing.assert_allclose(rise(t, [0, 0, -9.81]), [0, 0.5, -0.5])
    np.testing.assert_allclose(rise(t, [-1, 0, 0]), [0, 0, 0.3])
    rot, tt, held = _truth()
    with pytest.raises(ValueError, match="held flags"):
        manipulation_metrics(rot, tt, rot, tt, G, held[:5])

"""Stable temporal segments: articulation and relative-pose thresholds, smoothing, edge cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from c2dex_flow.contacts import frame_steps, hand_segments, rays_in_object, stable_segments, wrist_in_object


def _still(T: int) -> tuple[np.ndarray, np.ndarray]:
    return np.full((T, 15, 3), 0.1), np.tile(np.eye(4), (T, 1, 1))


def _covers(segments: list[tuple[int, int]], T: int) -> bool:
    return (segments[0][0] == 0 and segments[-1][1] == T
            and all(a[1] == b[0] for a, b in zip(segments, segments[1:], strict=False)))


def test_boundaries_fall_at_an_articulation_change():
    T = 30
    pose, H = _still(T)
    pose[12:18, 1] += 0.3 * np.arange(1, 7)[:, None]  # the index finger curls, 0.52 rad per frame, 11→17
    pose[18:, 1] = pose[17, 1]
    segs = stable_segments(pose, H, eps_theta=0.2, eps_trans=0.004, eps_rot=0.06, smooth=0)
    assert segs == [(0, 12), (12, 13), (13, 14), (14, 15), (15, 16), (16, 17), (17, 30)]
    assert _covers(segs, T)


def test_boundaries_fall_at_a_relative_pose_change():
    T = 20
    pose, H = _still(T)
    H[8:, :3, 3] += [0.02, 0.0, 0.0]  # the wrist slides 2 cm over the object between frames 7 and 8
    assert stable_segments(pose, H, smooth=0) == [(0, 8), (8, 20)]
    R = Rotation.from_rotvec([0.0, 0.0, 0.2]).as_matrix()
    H2 = np.tile(np.eye(4), (T, 1, 1))
    H2[5:, :3, :3] = R  # a 0.2 rad turn between frames 4 and 5
    assert stable_segments(pose, H2, smooth=0) == [(0, 5), (5, 20)]
    assert stable_segments(pose, H2, eps_rot=0.3, smooth=0) == [(0, 20)]


def test_smoothing_keeps_a_held_phase_whole_under_jitter_and_still_splits_at_the_change():
    rng = np.random.default_rng(0)
    T = 60
    pose, H = _still(T)
    pose[30:] += 0.25  # one large articulation change at frame 30 (norm 1.7 rad)
    noisy_pose = pose + rng.normal(scale=0.04, size=pose.shape)  # per-frame step norm ≈ 0.38 rad
    noisy_H = H.copy()
    noisy_H[:, :3, 3] += rng.normal(scale=0.003, size=(T, 3))  # a tracker's white 3 mm jitter
    literal = stable_segments(noisy_pose, noisy_H, smooth=0)
    assert max(b - a for a, b in literal) < 5  # the paper's literal test: jitter breaks everything
    segs = stable_segments(noisy_pose, noisy_H)  # defaults: σ = 2 frames
    assert _covers(segs, T)
    long = [(a, b) for a, b in segs if b - a >= 15]
    assert len(long) == 2
    assert long[0][0] <= 2 and 24 <= long[0][1] <= 30 and 30 <= long[1][0] <= 36 and long[1][1] >= T - 2


def test_one_frame_empty_and_invalid_frames():
    pose, H = _still(1)
    assert stable_segments(pose, H) == [(0, 1)]
    assert stable_segments(np.zeros((0, 15, 3)), np.zeros((0, 4, 4))) == []
    pose, H = _still(10)
    pose[4] = np.nan
    with pytest.raises(ValueError, match=r"pose contains NaN or inf at frame 4"):
        stable_segments(pose, H)
    valid = np.ones(10, bool)
    valid[4] = False
    assert stable_segments(pose, H, valid=valid) == [(0, 4), (5, 10)]
    H[7, 0, 3] = np.inf
    with pytest.raises(ValueError, match=r"hand_to_object contains NaN or inf at frame 7"):
        stable_segments(pose, H, valid=valid)
    with pytest.raises(ValueError, match="pose needs"):
        stable_segments(np.zeros((3, 16, 3)), np.tile(np.eye(4), (3, 1, 1)))


def test_wrist_in_object_and_frame_steps():
    T = 4
    rot = Rotation.from_rotvec(np.linspace([0, 0, 0], [0, 0, 0.3], T)).as_matrix()
    wrist = np.linspace([0.1, 0.0, 0.0], [0.1, 0.03, 0.0], T)
    obj = np.tile(np.eye(4), (T, 1, 1))
    obj[:, :3, 3] = wrist  # the object moves with the wrist: no relative translation
    H = wrist_in_object(rot, wrist, obj)
    np.testing.assert_allclose(H[:, :3, 3], 0.0, atol=1e-12)
    steps = frame_steps(np.zeros((T, 15, 3)), H)
    np.testing.assert_allclose(steps["rot"], 0.1, atol=1e-9)
    np.testing.assert_allclose(steps["trans"], 0.0, atol=1e-12)
    np.testing.assert_allclose(steps["theta"], 0.0)


def _camera_rays(T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A camera at the origin looking down +z at a wrist 0.5 m away; the object turned 90° about x,
    so the ray is the object frame's +y. (wrist (T, 3), camera centres (T, 3), object poses (T, 4, 4))."""
    wrist = np.tile([0.0, 0.0, 0.5], (T, 1))
    obj = np.tile(np.eye(4), (T, 1, 1))
    obj[:, :3, :3] = Rotation.from_rotvec([np.pi / 2, 0.0, 0.0]).as_matrix()
    obj[:, :3, 3] = [0.0, 0.02, 0.5]
    return wrist, np.zeros((T, 3)), obj


def test_rays_in_object_turn_with_the_object():
    wrist, centres, obj = _camera_rays(3)
    np.testing.assert_allclose(rays_in_object(wrist, centres, obj), np.tile([0.0, 1.0, 0.0], (3, 1)),
                               atol=1e-12)


def test_the_depth_split_keeps_a_hold_whose_depth_drifts_and_still_splits_a_lateral_slide():
    """A held hand whose depth relative to the object drifts 6 mm per frame along the camera ray
    (two monocular depth errors drifting apart) is one segment under the split test and broken
    into single frames by the paper's isotropic one; a 6 mm lateral step breaks both."""
    T = 20
    pose, H = _still(T)
    wrist, centres, obj = _camera_rays(T)
    rays = rays_in_object(wrist, centres, obj)
    drift = H.copy()
    drift[:, :3, 3] = np.arange(T)[:, None] * 0.006 * rays
    paper = stable_segments(pose, drift, smooth=0)
    assert len(paper) == T  # every frame its own segment
    assert stable_segments(pose, drift, smooth=0, eps_depth=0.012, rays=rays) == [(0, T)]
    assert len(stable_segments(pose, drift, smooth=0, eps_depth=0.005, rays=rays)) == T  # its bound holds
    slide = H.copy()
    slide[10:, :3, 3] += 0.006 * np.cross(rays[10:], [1.0, 0.0, 0.0])  # across the ray, frames 9 → 10
    assert stable_segments(pose, slide, smooth=0, eps_depth=0.012, rays=rays) == [(0, 10), (10, T)]
    steps = frame_steps(pose, drift, rays)
    np.testing.assert_allclose(steps["depth"], 0.006, atol=1e-12)
    np.testing.assert_allclose(steps["lateral"], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(steps["depth"], steps["lateral"]), steps["trans"], atol=1e-12)


def test_the_depth_split_refuses_bad_inputs():
    pose, H = _still(6)
    wrist, centres, obj = _camera_rays(6)
    rays = rays_in_object(wrist, centres, obj)
    with pytest.raises(ValueError, match="eps_depth needs rays"):
        stable_segments(pose, H, eps_depth=0.01)
    with pytest.raises(ValueError, match=r"rays needs shape \(6, 3\)"):
        stable_segments(pose, H, eps_depth=0.01, rays=rays[:5])
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="eps_depth must be > 0"):
            stable_segments(pose, H, eps_depth=bad, rays=rays)
    rays[2] = np.nan
    with pytest.raises(ValueError, match=r"rays contains NaN or inf at frame 2"):
        stable_segments(pose, H, eps_depth=0.01, rays=rays)
    valid = np.ones(6, bool)
    valid[2] = False  # an invalid frame's ray is not read
    assert stable_segments(pose, H, eps_depth=0.01, rays=rays, valid=valid) == [(0, 2), (3, 6)]


def test_hand_segments_builds_the_poses_and_rays_from_the_world_track():
    """A still hand whose wrist drifts 6 mm per frame away from the camera while the object stays
    (the two depths drifting apart): one segment with the split test, every frame its own with the
    paper's; the same as `stable_segments` on the poses and rays built by hand."""
    T = 12
    pose, _ = _still(T)
    wrist, centres, obj = _camera_rays(T)
    wrist = wrist + np.arange(T)[:, None] * [0.0, 0.0, 0.006]
    rot = np.tile(np.eye(3), (T, 1, 1))
    assert hand_segments(pose, rot, wrist, obj, centres, smooth=0, eps_depth=0.012) == [(0, T)]
    assert len(hand_segments(pose, rot, wrist, obj, centres, smooth=0)) == T
    H, rays = wrist_in_object(rot, wrist, obj), rays_in_object(wrist, centres, obj)
    assert (hand_segments(pose, rot, wrist, obj, centres, smooth=2.0, eps_depth=0.004)
            == stable_segments(pose, H, smooth=2.0, eps_depth=0.004, rays=rays))

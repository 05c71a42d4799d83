"""Stable contacts: DBSCAN's dominant cluster and its medoid, per-frame targets, empty cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from scipy.spatial.transform import Rotation

from c2dex_flow.contacts import (
    ContactObservations,
    StableContacts,
    dominant_medoid,
    frame_targets,
    framewise_targets,
    stable_contacts,
)


def _obs(frame, vertex, points) -> ContactObservations:
    points = np.asarray(points, np.float64).reshape(-1, 3)
    n = len(points)
    return ContactObservations(np.asarray(frame, np.int64), np.asarray(vertex, np.int64), points + 1.0,
                               points, np.ones(n))


def _poses(T: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    P = np.tile(np.eye(4), (T, 1, 1))
    P[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.5, size=(T, 3))).as_matrix()
    P[:, :3, 3] = rng.normal(scale=0.1, size=(T, 3))
    return P


def test_dbscan_keeps_the_dominant_cluster_and_its_medoid_is_a_member():
    rng = np.random.default_rng(1)
    big = np.array([0.02, 0.0, 0.0]) + rng.normal(scale=0.001, size=(8, 3))
    small = np.array([-0.02, 0.01, 0.0]) + rng.normal(scale=0.001, size=(4, 3))
    outliers = np.array([[0.0, 0.1, 0.0], [0.1, -0.1, 0.05]])
    points = np.concatenate([small, outliers, big])  # the dominant cluster is not the first one found
    i, size, spread = dominant_medoid(points, eps=0.005, min_samples=3)
    assert size == 8 and 6 <= i < 14  # a member of `big`
    d = cdist(big, big).sum(axis=1)
    assert i - 6 == int(np.argmin(d))  # the medoid minimises the summed distance to the others
    np.testing.assert_allclose(spread, np.linalg.norm(big - points[i], axis=1).mean())

    T = len(points)
    obs = _obs(np.arange(T), np.full(T, 7), points)
    stable = stable_contacts(obs, [(0, T)], eps=0.005, min_samples=3)
    assert len(stable) == 1
    assert stable.vertex.tolist() == [7] and stable.segment.tolist() == [0] and stable.support.tolist() == [8]
    assert any(np.array_equal(stable.point_canonical[0], p) for p in big)  # an observation, not a mean


def test_per_segment_and_per_vertex_and_all_noise_gives_nothing():
    rng = np.random.default_rng(2)
    frames, verts, pts = [], [], []
    for f in range(10):  # vertex 3: near p in frames 0..4, near q in frames 5..9
        frames.append(f)
        verts.append(3)
        centre = np.array([0.01, 0, 0]) if f < 5 else np.array([0, 0.02, 0])
        pts.append(centre + rng.normal(scale=5e-4, size=3))
    for f in range(10):  # vertex 5: scattered 5 cm apart, never a cluster
        frames.append(f)
        verts.append(5)
        pts.append(np.array([0.05 * f, 0, 0]))
    stable = stable_contacts(_obs(frames, verts, pts), [(0, 5), (5, 10)], eps=0.005, min_samples=3)
    assert stable.segment.tolist() == [0, 1] and stable.vertex.tolist() == [3, 3]
    np.testing.assert_allclose(stable.point_canonical[0], [0.01, 0, 0], atol=3e-3)
    np.testing.assert_allclose(stable.point_canonical[1], [0, 0.02, 0], atol=3e-3)
    assert (stable.support == 5).all() and (stable.spread < 2e-3).all()
    # a frame outside every segment contributes nothing
    only = stable_contacts(_obs(frames, verts, pts), [(0, 2)], eps=0.005, min_samples=3)
    assert len(only) == 0


def test_frame_targets_follow_the_object_pose_of_every_frame_of_the_segment():
    P = _poses(10)
    stable = StableContacts(segment=np.array([0, 0, 2]), vertex=np.array([9, 2, 4]),
                            point_canonical=np.array([[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]]),
                            support=np.array([3, 3, 3]), spread=np.zeros(3))
    frame, vertex, target = frame_targets(stable, [(0, 4), (4, 5), (7, 10)], P)
    assert frame.tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 7, 8, 9]
    assert vertex.tolist() == [2, 9, 2, 9, 2, 9, 2, 9, 4, 4, 4]
    for f, v, x in zip(frame, vertex, target, strict=True):
        local = {9: [0.01, 0, 0], 2: [0, 0.01, 0], 4: [0, 0, 0.01]}[int(v)]
        np.testing.assert_allclose(x, P[f, :3, :3] @ local + P[f, :3, 3], atol=1e-12)


def test_framewise_targets_map_each_observation_by_its_own_frame():
    P = _poses(4, seed=3)
    obs = _obs([2, 0, 2], [1, 1, 0], [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]])
    frame, vertex, target = framewise_targets(obs, P)
    assert frame.tolist() == [0, 2, 2] and vertex.tolist() == [1, 0, 1]
    np.testing.assert_allclose(target[0], P[0, :3, :3] @ [0, 0.01, 0] + P[0, :3, 3], atol=1e-12)
    np.testing.assert_allclose(target[1], P[2, :3, :3] @ [0, 0, 0.01] + P[2, :3, 3], atol=1e-12)
    with pytest.raises(ValueError, match="object_poses has 2 frames"):
        framewise_targets(obs, P[:2])


def test_empty_and_one_frame_sequences_give_clean_empty_results():
    empty = ContactObservations.empty()
    for stable in (stable_contacts(empty, [(0, 1)]), stable_contacts(_obs([0], [3], [[0, 0, 0]]), [(0, 1)]),
                   stable_contacts(_obs([0], [3], [[0, 0, 0]]), [])):
        assert len(stable) == 0
        assert stable.point_canonical.shape == (0, 3) and stable.support.dtype == np.int64
    frame, vertex, target = frame_targets(StableContacts.empty(), [(0, 1)], _poses(1))
    assert frame.shape == (0,) and vertex.shape == (0,) and target.shape == (0, 3)
    frame, vertex, target = framewise_targets(empty, _poses(1))
    assert frame.shape == (0,) and target.shape == (0, 3)
    # one frame, min_samples=1: every observation is its own cluster; the medoid is it
    one = stable_contacts(_obs([0, 0], [3, 4], [[0, 0, 0], [0.01, 0, 0]]), [(0, 1)], eps=0.005, min_samples=1)
    assert one.vertex.tolist() == [3, 4] and (one.support == 1).all() and (one.spread == 0).all()


def test_bad_segments_and_parameters_are_refused():
    obs = _obs([0, 1, 2], [0, 0, 0], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="overlaps"):
        stable_contacts(obs, [(0, 2), (1, 3)])
    with pytest.raises(ValueError, match="non-empty"):
        stable_contacts(obs, [(2, 2)])
    with pytest.raises(ValueError, match="eps"):
        stable_contacts(obs, [(0, 3)], eps=0.0)
    cols = stable_contacts(obs, [(0, 3)], eps=0.01, min_samples=3).columns()
    assert StableContacts.from_columns(cols).support.tolist() == [3]


def test_min_support_drops_a_contact_seen_in_too_few_of_its_segment_frames():
    rng = np.random.default_rng(3)
    brief = rng.normal(scale=0.001, size=(6, 3))              # vertex 1: 6 of the segment's 20 frames
    steady = 0.03 + rng.normal(scale=0.001, size=(16, 3))     # vertex 2: 16 of 20
    obs = _obs(np.r_[np.arange(6), np.arange(16)], np.r_[np.full(6, 1), np.full(16, 2)],
               np.vstack([brief, steady]))
    segments = [(0, 20)]
    assert set(stable_contacts(obs, segments, 0.01, 5).vertex) == {1, 2}          # off by default
    assert set(stable_contacts(obs, segments, 0.01, 5, min_support=0.3).vertex) == {1, 2}
    assert set(stable_contacts(obs, segments, 0.01, 5, min_support=0.5).vertex) == {2}
    assert len(stable_contacts(obs, segments, 0.01, 5, min_support=0.9)) == 0
    with pytest.raises(ValueError, match="min_support"):
        stable_contacts(obs, segments, 0.01, 5, min_support=1.5)

"""Contact observations: silhouette overlap, camera rays, the normal and distance tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from c2dex_flow.contacts import ContactObservations, observe_contacts
from c2dex_flow.geometry.camera import intrinsics_from_fov, look_at
from c2dex_flow.hand import load_human_hand
from c2dex_flow.io.hoi import CameraTrack

HALF = 0.05  # the object: a 10 cm cube centred on its frame's origin


def _cube() -> trimesh.Trimesh:
    return trimesh.creation.box((2 * HALF, 2 * HALF, 2 * HALF))


def _pose(rotvec=(0.3, -0.2, 0.5), t=(0.1, 0.05, -0.02)) -> np.ndarray:
    P = np.eye(4)
    P[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    P[:3, 3] = t
    return P


def _world(P: np.ndarray, local: np.ndarray) -> np.ndarray:
    return local @ P[:3, :3].T + P[:3, 3]


def _camera(eye: np.ndarray, target: np.ndarray, T: int = 1, w: int = 200, h: int = 150) -> CameraTrack:
    E = look_at(eye, target, up=(0.3, 0.2, 1.0))
    return CameraTrack(intrinsics_from_fov(w, h, 50), np.tile(E, (T, 1, 1)), w, h)


def _slab(center_y: float, thickness: float = 0.004, size: float = 0.04) -> trimesh.Trimesh:
    """A thin subdivided slab parallel to the cube's −y face (object frame), centred at y = center_y."""
    slab = trimesh.creation.box((size, thickness, size))
    slab = slab.subdivide().subdivide().subdivide()
    slab.apply_translation([0, center_y, 0])
    return slab


def _scene(local_hand: trimesh.Trimesh, P: np.ndarray, T: int = 1):
    """Hand mesh (object frame) posed with the object; camera in front of the −y face."""
    verts = np.tile(_world(P, local_hand.vertices)[None], (T, 1, 1))
    normals = np.tile((local_hand.vertex_normals @ P[:3, :3].T)[None], (T, 1, 1))
    eye = _world(P, np.array([[0.05, -0.45, 0.08]]))[0]
    cam = _camera(eye, P[:3, 3], T)
    return verts, normals, np.asarray(local_hand.faces), np.tile(P, (T, 1, 1)), cam


def test_patch_resting_on_a_face_is_observed_on_that_face():
    P = _pose()
    slab = _slab(-HALF - 0.002)  # back side touches the cube's −y face
    verts, normals, faces, poses, cam = _scene(slab, P)
    obs = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5)
    assert len(obs) > 0
    local = slab.vertices[obs.vertex]
    # only the touching side: its normals point into the cube (+y), the far side's face the camera
    np.testing.assert_allclose(local[:, 1], -HALF, atol=1e-9)
    back_interior = np.flatnonzero((np.abs(slab.vertices[:, 1] + HALF) < 1e-9)
                                   & (np.abs(slab.vertices[:, [0, 2]]).max(axis=1) < 0.0199))
    assert set(back_interior) <= set(obs.vertex.tolist())
    # the hits lie on the −y face, at the vertices themselves, with w = 1 inside the patch
    np.testing.assert_allclose(obs.point_canonical[:, 1], -HALF, atol=1e-6)
    np.testing.assert_allclose(obs.point_canonical, local, atol=1e-5)
    inner = np.isin(obs.vertex, back_interior)
    np.testing.assert_allclose(obs.score[inner], 1.0, atol=1e-6)
    assert (obs.score > 0.5).all()
    # camera-frame points are the same hits through object → world → camera
    E = cam.world_to_cam[0]
    np.testing.assert_allclose(obs.point_cam, _world(E @ P, obs.point_canonical), atol=1e-9)
    assert (obs.frame == 0).all() and obs.frame.dtype == np.int64


def test_finger_floating_in_front_is_rejected_by_the_normal_and_the_distance_tests():
    P = _pose()
    finger = trimesh.creation.cylinder(0.008, 0.06, sections=24)
    finger.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]))  # along x
    finger.apply_translation([0, -HALF - 0.03, 0])  # 3 cm in front of the −y face, occluding it
    finger = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(finger.vertices, finger.faces, 0.004))
    verts, normals, faces, poses, cam = _scene(finger, P)
    to_camera = cam.world_to_cam[0, :3, :3].T @ np.array([0, 0, -1.0])  # world direction to the camera
    facing_camera = normals[0] @ to_camera > 0.2

    loose = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5, max_distance=None)
    assert len(loose) > 0  # the finger's underside faces the cube: only a 3-D test can reject it
    assert not facing_camera[loose.vertex].any()  # the normal test rejects every camera-facing vertex
    assert facing_camera[_rays_through(_cube().apply_transform(P), verts[0], cam)].any()  # it occludes

    strict = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5, max_distance=0.01)
    assert len(strict) == 0
    assert strict.point_cam.shape == (0, 3) and strict.point_canonical.shape == (0, 3)


def _rays_through(mesh: trimesh.Trimesh, points: np.ndarray, cam: CameraTrack) -> np.ndarray:
    """Indices of the points whose camera ray passes through `mesh` (a check without rendering)."""
    E = cam.world_to_cam[0]
    centre = -E[:3, :3].T @ E[:3, 3]
    d = points - centre
    hit = mesh.ray.intersects_any(np.broadcast_to(centre, d.shape), d / np.linalg.norm(d, axis=1)[:, None])
    return np.flatnonzero(hit)


def test_nearest_hit_sees_a_contact_on_the_far_side():
    P = _pose()
    slab = _slab(HALF + 0.002)  # touches the +y face, hidden behind the cube from the camera
    verts, normals, faces, poses, cam = _scene(slab, P)
    first = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5)
    assert len(first) == 0  # the first hit is the front face: wrong normal, 10 cm away
    nearest = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5, hit="nearest")
    assert len(nearest) > 0
    np.testing.assert_allclose(nearest.point_canonical[:, 1], HALF, atol=1e-6)
    np.testing.assert_allclose(slab.vertices[nearest.vertex, 1], HALF, atol=1e-9)


def test_frames_move_and_observations_follow_the_object():
    T = 3
    slab = _slab(-HALF - 0.002)
    P0 = _pose()
    verts, normals, faces, _, cam = _scene(slab, P0, T)
    poses = np.tile(P0, (T, 1, 1))
    shift = np.array([0.0, 0.0, 0.3])  # frame 1: the object (not the hand) moves away
    poses[1, :3, 3] += shift
    obs = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5)
    assert set(obs.frame.tolist()) == {0, 2}
    a, b = obs.frame == 0, obs.frame == 2
    np.testing.assert_array_equal(obs.vertex[a], obs.vertex[b])
    np.testing.assert_allclose(obs.point_canonical[a], obs.point_canonical[b], atol=1e-9)
    assert np.all(np.diff(obs.frame) >= 0)
    cols = obs.columns()
    back = ContactObservations.from_columns(cols)
    np.testing.assert_array_equal(back.vertex, obs.vertex)


def test_no_overlap_and_empty_inputs_give_empty_observations():
    P = _pose()
    slab = _slab(-HALF - 0.002)
    verts, normals, faces, poses, cam = _scene(slab, P, T=2)
    away = poses.copy()
    away[:, :3, 3] += [2.0, 0.0, 0.0]  # the object far outside the view
    obs = observe_contacts(verts, normals, faces, _cube(), away, cam, gamma_n=0.5)
    assert len(obs) == 0
    assert obs.frame.shape == (0,) and obs.vertex.shape == (0,) and obs.score.shape == (0,)
    assert obs.point_cam.shape == (0, 3) and obs.point_canonical.shape == (0, 3)
    none_valid = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5,
                                  valid=np.zeros(2, bool))
    assert len(none_valid) == 0


def test_nan_hand_vertices_name_the_array_and_frame():
    P = _pose()
    verts, normals, faces, poses, cam = _scene(_slab(-HALF - 0.002), P, T=4)
    verts[2, 5] = np.nan
    with pytest.raises(ValueError, match=r"hand_vertices contains NaN or inf at frame 2"):
        observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5)
    valid = np.array([True, True, False, True])  # an invalid frame may hold NaN
    obs = observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5, valid=valid)
    assert len(obs) > 0 and 2 not in set(obs.frame.tolist())
    poses[1, 0, 3] = np.nan
    with pytest.raises(ValueError, match=r"object_poses contains NaN or inf at frame 1"):
        observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5, valid=valid)


def test_bad_shapes_are_named():
    P = _pose()
    verts, normals, faces, poses, cam = _scene(_slab(-HALF - 0.002), P, T=2)
    with pytest.raises(ValueError, match="hand_normals"):
        observe_contacts(verts, normals[:, :-1], faces, _cube(), poses, cam, gamma_n=0.5)
    with pytest.raises(ValueError, match="object_poses"):
        observe_contacts(verts, normals, faces, _cube(), poses[:1], cam, gamma_n=0.5)
    with pytest.raises(ValueError, match="hit"):
        observe_contacts(verts, normals, faces, _cube(), poses, cam, gamma_n=0.5, hit="last")


def test_anny_palm_pressed_on_a_box_face():
    hand = load_human_hand("anny", dtype=torch.float64)
    with torch.no_grad():
        out = hand(torch.zeros(1, 15, 3))
    verts, normals = out.vertices.numpy(), out.normals.numpy()
    faces = out.faces.numpy()
    palm = hand.vertex_sets["palm"]
    n = normals[0, palm].mean(axis=0)
    n /= np.linalg.norm(n)  # out of the palm, towards the box
    # the box's face is the plane through the palm's most protruding vertex, normal −n
    offset = (verts[0, palm] @ n).max()
    centre = verts[0, palm].mean(axis=0)
    centre = centre + (offset - centre @ n) * n
    R = Rotation.align_vectors([-n], [[0.0, -1.0, 0.0]])[0].as_matrix()  # object −y face normal ↦ −n
    P = np.eye(4)
    P[:3, :3] = R
    P[:3, 3] = centre + n * 0.1  # a 20 cm cube whose −y face is that plane
    box = trimesh.creation.box((0.2, 0.2, 0.2))
    cam = _camera(centre - 0.5 * n + np.cross(n, [0.0, 0.0, 1.0]) * 0.1, centre, w=320, h=240)
    obs = observe_contacts(verts, normals, faces, box, P[None], cam, gamma_n=0.5, max_distance=0.01)
    gap = offset - verts[0] @ n  # distance of each vertex behind the plane
    assert len(obs) > 20
    assert (gap[obs.vertex] <= 0.01 + 1e-9).all()
    assert (normals[0, obs.vertex] @ n > 0.4).all()  # the palm side, never the back of the hand
    touching = palm[gap[palm] < 0.003]
    assert np.isin(touching, obs.vertex).mean() > 0.8
    np.testing.assert_allclose(obs.point_canonical[:, 1], -0.1, atol=1e-6)


def test_depth_offsets_recover_a_common_along_ray_offset():
    """The optional depth-offset gate: the median gap per frame, smoothed, ignores hits outside
    the window, and fills frames without hits from their neighbours."""
    from c2dex_flow.contacts.observe import depth_offsets

    rng = np.random.default_rng(0)
    frame = np.repeat(np.arange(10), 20)
    gap = 0.03 + rng.normal(scale=0.002, size=len(frame))
    gap[::10] = 0.5  # spurious far hits, outside the window
    keep = frame != 5  # frame 5 has no hit at all
    offsets = depth_offsets(frame[keep], gap[keep], 10, window=0.08)
    assert np.allclose(offsets, 0.03, atol=0.003)
    assert np.all(depth_offsets(frame, gap, 10, window=0.001) == 0.0)  # nothing inside: no offset


def test_a_low_depth_quantile_finds_the_touching_vertices_of_a_hand_off_in_depth():
    """A touching patch and two patches hovering 15 mm in front of the face, all moved 2 cm
    towards the camera (a monocular depth error). A 1 cm gate from the vertex sees nothing; from
    the frame's depth offset at a low quantile it sees the touching patch and no hovering one; at
    the median (the hovering patches are the majority) the offset follows them instead."""
    P = _pose()
    touching = _slab(-HALF - 0.002, size=0.02)
    hovering = [_slab(-HALF - 0.017, size=0.02).apply_translation([dx, 0.0, 0.0]) for dx in (-0.03, 0.03)]
    hand = trimesh.util.concatenate([touching, *hovering])
    n_touch = len(touching.vertices)
    verts, normals, faces, poses, cam = _scene(hand, P)
    eye = _world(P, np.array([[0.05, -0.45, 0.08]]))[0]
    towards = (P[:3, 3] - eye) / np.linalg.norm(P[:3, 3] - eye)
    verts = verts - 0.02 * towards
    facing = np.flatnonzero(hand.vertex_normals[:, 1] > 0.5)  # the sides facing the cube's −y face
    mesh = _cube()
    plain = observe_contacts(verts, normals, faces, mesh, poses, cam, 0.5, 0.01, hit="nearest")
    assert len(plain) == 0
    low = observe_contacts(verts, normals, faces, mesh, poses, cam, 0.5, 0.01, hit="nearest",
                           depth_window=0.06, depth_quantile=0.1)
    assert len(low) > 20 and (low.vertex < n_touch).all()
    assert np.isin(facing[facing < n_touch], low.vertex).mean() > 0.8
    median = observe_contacts(verts, normals, faces, mesh, poses, cam, 0.5, 0.01, hit="nearest",
                              depth_window=0.06, depth_quantile=0.5)
    assert len(median) > 20 and (median.vertex >= n_touch).mean() > 0.8
    for bad in ({"depth_window": 0.0}, {"depth_window": float("nan")},
                {"depth_window": 0.06, "depth_quantile": 1.5}):
        with pytest.raises(ValueError, match="depth_window must be|depth_quantile must lie"):
            observe_contacts(verts, normals, faces, mesh, poses, cam, 0.5, 0.01, **bad)

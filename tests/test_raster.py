"""Cameras and OpenCV rasterisation: projections, silhouettes, painter's ordering."""

from __future__ import annotations

import numpy as np
import trimesh

from c2dex_flow.geometry.camera import PinholeCamera, intrinsics_from_fov, look_at
from c2dex_flow.geometry.raster import ShadedMesh, render, silhouette


def _camera(eye=(0.0, -0.6, 0.0), target=(0.0, 0.0, 0.0), w=320, h=240):
    return PinholeCamera(intrinsics_from_fov(w, h, 60), look_at(np.array(eye), np.array(target)), w, h)


def test_look_at_projects_target_to_the_centre_and_up_to_minus_v():
    cam = _camera()
    uv, z = cam.project(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]))
    np.testing.assert_allclose(uv[0], [(320 - 1) / 2, (240 - 1) / 2], atol=1e-9)
    assert z[0] == np.float64(0.6) or abs(z[0] - 0.6) < 1e-12
    assert uv[1, 1] < uv[0, 1]  # world up is image up (v decreases), OpenCV y down
    np.testing.assert_allclose(cam.center, [0, -0.6, 0], atol=1e-12)
    R = cam.world_to_cam[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0


def test_sphere_silhouette_matches_its_analytic_area():
    cam = _camera()
    r, d = 0.05, 0.6
    sphere = trimesh.creation.icosphere(4, r)
    mask = silhouette(cam, sphere.vertices, sphere.faces)
    f = cam.K[0, 0]
    # the silhouette of a sphere is a circle of angular radius asin(r/d)
    radius_px = f * np.tan(np.arcsin(r / d))
    expected = np.pi * radius_px ** 2
    assert abs(mask.sum() - expected) / expected < 0.015
    assert mask[120, 160] and not mask[5, 5]


def test_painter_draws_the_nearer_object_on_top_and_culls_behind_camera():
    cam = _camera()
    near = trimesh.creation.box((0.05, 0.05, 0.05))
    near.apply_translation([0, -0.2, 0])
    far = trimesh.creation.box((0.2, 0.2, 0.2))
    far.apply_translation([0, 0.2, 0])
    behind = trimesh.creation.box((0.5, 0.01, 0.5))
    behind.apply_translation([0, -1.0, 0])  # behind the camera: must not appear
    img = render(cam, [ShadedMesh(near.vertices, near.faces, (0.0, 0.0, 1.0)),
                       ShadedMesh(far.vertices, far.faces, (1.0, 0.0, 0.0)),
                       ShadedMesh(behind.vertices, behind.faces, (0.0, 1.0, 0.0))])
    centre = img[120, 160].astype(int)
    assert centre[2] > 100 and centre[0] < 30  # red (BGR) = the near box
    edge = img[120, 160 + 25].astype(int)  # outside the near box (±17 px), inside the far (±35)
    assert edge[0] > 100 and edge[2] < 30  # blue = the far box around it
    b, g, r = (img[..., i].astype(int) for i in range(3))
    green = (g > b + 50) & (g > r + 50)
    assert not green.any()
    assert (np.abs(img[5, 5].astype(int) - [235, 230, 225]) <= 1).all()

"""Seeded surface samples: reproducible, on the surface, with outward unit normals."""

from __future__ import annotations

import numpy as np
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.geometry.mesh_distance import signed_closest_points
from c2dex_flow.geometry.shapes import mug_mesh


def test_samples_are_reproducible_on_surface_and_outward():
    model = ObjectModel.from_trimesh(mug_mesh(), name="mug")
    points, normals = model.sample(2000, seed=11)
    again = model.sample(2000, seed=11)
    assert np.array_equal(points, again.points) and np.array_equal(normals, again.normals)
    assert not np.array_equal(points, model.sample(2000, seed=12).points)
    assert points.shape == normals.shape == (2000, 3)

    _, distance, _ = trimesh.proximity.closest_point(model.mesh, points)
    assert distance.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    step = 1e-4
    outside = signed_closest_points(model.mesh, points + step * normals).distance
    inside = signed_closest_points(model.mesh, points - step * normals).distance
    assert (outside > 0).mean() > 0.99 and (inside < 0).mean() > 0.99


def test_samples_are_area_uniform():
    model = ObjectModel.from_trimesh(trimesh.creation.box([0.1, 0.1, 0.4]), name="slab")
    points, normals = model.sample(20000, seed=0)
    on_ends = np.abs(normals[:, 2]) > 0.5
    # the two 0.1 x 0.1 ends hold 0.02 of 0.18 m^2 of area
    assert abs(on_ends.mean() - 0.02 / 0.18) < 0.01

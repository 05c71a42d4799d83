"""Building blocks of the hand models: rotations, kinematic tree, vertex normals."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from c2dex_flow.hand import MANO_PARENTS
from c2dex_flow.hand.kinematics import KinematicTree
from c2dex_flow.hand.mesh import VertexNormals, outward_faces
from c2dex_flow.hand.rotation import axis_angle_to_matrix, rotation_between


def test_axis_angle_matches_scipy_including_tiny_angles():
    rng = np.random.default_rng(0)
    vectors = np.concatenate(
        [rng.standard_normal((20, 3)) * 2.0, rng.standard_normal((5, 3)) * 1e-5, np.zeros((1, 3))]
    )
    ours = axis_angle_to_matrix(torch.tensor(vectors)).numpy()
    np.testing.assert_allclose(ours, Rotation.from_rotvec(vectors).as_matrix(), atol=1e-12)


def test_axis_angle_gradients_at_and_away_from_zero():
    for scale in (0.0, 1e-4, 1.5):
        x = (scale * torch.randn(4, 3, dtype=torch.float64)).requires_grad_()
        assert torch.autograd.gradcheck(axis_angle_to_matrix, (x,))


def test_rotation_between_maps_a_onto_b():
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(10, 3, generator=gen, dtype=torch.float64)
    b = torch.randn(10, 3, generator=gen, dtype=torch.float64)
    r = rotation_between(a, b)
    mapped = (r @ a[..., None])[..., 0]
    torch.testing.assert_close(
        mapped / mapped.norm(dim=-1, keepdim=True), b / b.norm(dim=-1, keepdim=True)
    )
    torch.testing.assert_close(
        r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(10, 3, 3)
    )
    torch.testing.assert_close(torch.linalg.det(r), torch.ones(10, dtype=torch.float64))


def test_kinematic_tree_levels():
    tree = KinematicTree.from_parents(MANO_PARENTS)
    assert tree.levels == ((0,), (1, 4, 7, 10, 13), (2, 5, 8, 11, 14), (3, 6, 9, 12, 15))
    with pytest.raises(ValueError, match="single root"):
        KinematicTree.from_parents([-1, -1, 0])


def _reference_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    out = np.zeros_like(vertices)
    for a, b, c in faces:
        n = np.cross(vertices[b] - vertices[a], vertices[c] - vertices[a])
        out[[a, b, c]] += n
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def test_vertex_normals_match_reference_and_gradients():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    faces = torch.as_tensor(mesh.faces, dtype=torch.int64)
    rng = np.random.default_rng(1)
    frames = [mesh.vertices * rng.uniform(0.5, 2.0, size=3) for _ in range(2)]
    planar = torch.tensor(np.stack(frames, axis=-1).transpose(1, 0, 2))  # (3, V, 2)
    normals = VertexNormals(faces, len(mesh.vertices))
    ours = normals(planar)
    for t, frame in enumerate(frames):
        np.testing.assert_allclose(
            ours[..., t].T.numpy(), _reference_normals(frame, mesh.faces), atol=1e-12
        )
    assert torch.autograd.gradcheck(normals, (planar.clone().requires_grad_(),))


def test_outward_faces_flips_inward_winding():
    mesh = trimesh.creation.icosphere(subdivisions=1)
    vertices = torch.as_tensor(mesh.vertices)
    faces = torch.as_tensor(mesh.faces, dtype=torch.int64)
    assert torch.equal(outward_faces(vertices, faces), faces)
    assert torch.equal(outward_faces(vertices, faces[:, [0, 2, 1]]), faces)

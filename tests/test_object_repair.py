"""Mesh repair: holes, duplicate vertices, inverted normals, overlapping bodies, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from c2dex_flow.geometry import ObjectModel, RepairConfig, repair_mesh
from c2dex_flow.geometry.shapes import box_mesh


def box_without_face() -> trimesh.Trimesh:
    box = box_mesh((0.06, 0.08, 0.10))
    side = np.flatnonzero(box.face_normals[:, 0] > 0.5)  # the two triangles of the +x side
    assert len(side) == 2
    faces = np.delete(box.faces, side, axis=0)
    return trimesh.Trimesh(box.vertices, faces, process=False)


def open_plane() -> trimesh.Trimesh:
    grid = np.linspace(0.0, 0.1, 5)
    vertices = np.array([[x, y, 0.0] for x in grid for y in grid])
    faces = []
    for i in range(4):
        for j in range(4):
            a = i * 5 + j
            faces += [[a, a + 5, a + 1], [a + 1, a + 5, a + 6]]
    return trimesh.Trimesh(vertices, faces, process=False)


def test_box_with_a_face_removed_is_closed():
    broken = box_without_face()
    assert not broken.is_watertight
    fixed, report = repair_mesh(broken, "box_hole.obj")
    assert fixed.is_watertight and fixed.is_winding_consistent
    assert report.holes_filled == 1 and not report.was_watertight
    assert fixed.volume == pytest.approx(0.06 * 0.08 * 0.10, rel=1e-9)
    model = ObjectModel.from_trimesh(broken, name="box_hole.obj")
    assert model.mesh.is_watertight
    assert model.repair_report.holes_filled == 1


def test_triangle_soup_is_merged():
    box = box_mesh()
    soup = trimesh.Trimesh(
        box.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False
    )
    fixed, report = repair_mesh(soup, "soup")
    assert fixed.is_watertight and len(fixed.vertices) == 8
    assert report.merged_vertices == 28


def test_nearly_coincident_vertices_are_merged():
    box = box_mesh()
    soup = box.triangles.reshape(-1, 3) + np.random.default_rng(0).normal(scale=1e-9, size=(36, 3))
    fixed, _ = repair_mesh(trimesh.Trimesh(soup, np.arange(36).reshape(-1, 3), process=False))
    assert fixed.is_watertight and len(fixed.vertices) == 8


def test_a_fin_of_reversed_twin_faces_is_cancelled():
    """Decimated scans (TACO's GeneOH meshes) carry a face and its reversed twin on an edge.

    Kept once, as trimesh's unique_faces would, the twin leaves three faces on its edges.
    """
    box = box_mesh((0.06, 0.08, 0.10))
    a, b = box.faces[0][:2]
    vertices = np.vstack([box.vertices, box.vertices[[a, b]].mean(axis=0) + [0.0, 0.0, 0.2]])
    tip = len(vertices) - 1
    # each winding twice (the 3rd a rotation of the 1st): the windings still cancel
    fin = [[a, b, tip], [tip, b, a], [b, tip, a], [a, tip, b]]
    broken = trimesh.Trimesh(vertices, np.vstack([box.faces, fin]), process=False)
    assert not broken.is_watertight
    fixed, report = repair_mesh(broken, "fin.obj")
    assert fixed.is_watertight and report.removed_faces == 4 and report.holes_filled == 0
    assert len(fixed.vertices) == 8
    assert fixed.volume == pytest.approx(0.06 * 0.08 * 0.10, rel=1e-9)


def test_repeated_faces_of_one_winding_keep_one():
    box = box_mesh()
    doubled = trimesh.Trimesh(box.vertices, np.vstack([box.faces, box.faces[:4]]), process=False)
    fixed, report = repair_mesh(doubled, "doubled")
    assert fixed.is_watertight and report.removed_faces == 4 and len(fixed.faces) == 12


def test_inverted_mesh_is_turned_outward():
    box = box_mesh()
    box.invert()
    assert box.volume < 0
    fixed, report = repair_mesh(box, "inverted")
    assert report.inverted and fixed.volume > 0


def test_overlapping_bodies_are_unioned():
    first, second = box_mesh(), box_mesh()
    second.apply_translation([0.03, 0.0, 0.0])
    both = trimesh.util.concatenate([first, second])
    fixed, report = repair_mesh(both, "two_boxes")
    assert report.bodies == 2 and report.unioned
    assert fixed.volume == pytest.approx(0.09 * 0.08 * 0.10, rel=1e-6)
    kept, report = repair_mesh(both, "two_boxes", RepairConfig(union_bodies=False))
    assert not report.unioned and kept.is_watertight


@pytest.mark.parametrize(
    "mesh, why",
    [
        (
            trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]], process=False),
            "encloses no volume",
        ),
        (open_plane(), "encloses no volume"),
    ],
    ids=["single_triangle", "open_plane"],
)
def test_unrepairable_mesh_names_the_file(tmp_path, mesh, why):
    path = tmp_path / "broken.obj"
    mesh.export(path)
    with pytest.raises(ValueError) as info:
        ObjectModel.from_file(path)
    message = str(info.value)
    assert str(path) in message and why in message and "cannot repair" in message
    assert "\n" not in message


def test_hole_filling_can_be_disabled():
    with pytest.raises(ValueError, match="open or non-manifold edges"):
        repair_mesh(box_without_face(), "box_hole.obj", RepairConfig(fill_holes=False))


def test_no_repair_rejects_open_mesh():
    with pytest.raises(ValueError, match="not a closed"):
        ObjectModel.from_trimesh(box_without_face(), name="box_hole.obj", repair=False)

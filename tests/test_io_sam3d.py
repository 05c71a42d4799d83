"""SAM 3D Objects directory (mesh + pose.json): convention, metric scale, round trip, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from c2dex_flow.io.errors import FormatError
from c2dex_flow.io.sam3d import (
    GLB_FROM_LOCAL,
    estimate_metric_scale,
    load_sam3d,
    mesh_diameter,
    read_sam3d,
    write_sam3d,
)


def metric_mesh() -> trimesh.Trimesh:
    """A 6 x 4 x 10 cm box with an off-centre origin, in metres."""
    box = trimesh.creation.box(extents=(0.06, 0.04, 0.10))
    return trimesh.Trimesh(box.vertices + [0.01, -0.005, 0.02], box.faces, process=False)


def random_pose(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), np.r_[rng.normal(size=2) * 0.1, 0.6 + rng.random()]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_round_trip_with_real_mesh(tmp_path, seed):
    mesh = metric_mesh()
    R, t = random_pose(seed)
    m = [0.37, 1.0, 2.5][seed]
    write_sam3d(tmp_path / "obj", mesh, R, t, m, frame_idx=4)
    doc = json.loads((tmp_path / "obj" / "pose.json").read_text())
    assert doc["camera"] == "pytorch3d" and doc["mesh"] == "mesh.glb" and doc["mesh_frame"] == "glb"
    assert len(doc["rotation_wxyz"]) == 4 and doc["metric_scale"] == m and doc["frame_idx"] == 4
    stored = trimesh.load(tmp_path / "obj" / "mesh.glb", force="mesh", process=False)
    assert np.abs(stored.vertices @ GLB_FROM_LOCAL.T).max() == pytest.approx(0.5, rel=1e-6)  # tool cube
    obj = load_sam3d(tmp_path / "obj")
    np.testing.assert_allclose(obj.mesh.vertices, mesh.vertices, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(obj.mesh.faces, mesh.faces)
    np.testing.assert_allclose(obj.R, R, atol=1e-12)
    np.testing.assert_allclose(obj.t, t, atol=1e-12)
    assert obj.metric_scale == m and obj.frame_idx == 4 and obj.T.shape == (4, 4)
    # Posed vertices agree with the tool's own transform followed by PyTorch3D -> OpenCV.
    raw = read_sam3d(tmp_path / "obj")
    p3d = raw.points_p3d(raw.vertices_local) * m
    np.testing.assert_allclose(p3d * [-1, -1, 1], obj.mesh.vertices @ obj.R.T + obj.t, atol=1e-9)


def test_hand_computed_convention(tmp_path):
    """q = 90 deg about z, s = 2, t = (0, 0, 5): local (1,0,0) -> p3d (0,-2,5) -> OpenCV (0,2,5)."""
    c = np.cos(np.pi / 4)
    local = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])
    glb = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # (x, z, -y) of each local point
    np.testing.assert_allclose(glb @ GLB_FROM_LOCAL.T, local)
    trimesh.Trimesh(glb, [[0, 1, 2]], process=False).export(tmp_path / "mesh.glb")
    (tmp_path / "pose.json").write_text(json.dumps({
        "rotation_wxyz": [[c, 0, 0, c]], "translation": [[0, 0, 5]], "scale": [[2, 2, 2]],
        "camera": "pytorch3d", "mesh": "mesh.glb", "mesh_frame": "glb"}))
    obj = load_sam3d(tmp_path, metric_scale=0.1)
    np.testing.assert_allclose(obj.mesh.vertices, 0.2 * local, atol=1e-7)  # metres: 0.1 * 2 * local
    posed = obj.mesh.vertices @ obj.R.T + obj.t
    expected = 0.1 * np.array([[0.0, 2, 5], [-2, 0, 5], [0, 0, 7]])
    np.testing.assert_allclose(posed, expected, atol=1e-7)
    np.testing.assert_allclose(obj.R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)  # C R(q)^T
    assert np.linalg.det(obj.R) == pytest.approx(1.0)


def test_metric_scale_needed_and_estimated(tmp_path):
    mesh = metric_mesh()
    R, t = random_pose(5)
    write_sam3d(tmp_path, mesh, R, t, 0.42, store_metric_scale=False, tool_scale=1.7)
    assert "metric_scale" not in json.loads((tmp_path / "pose.json").read_text())
    with pytest.raises(FormatError, match=r"pose\.json: no metric_scale \(SAM 3D units are not metric\)"):
        load_sam3d(tmp_path)
    raw = read_sam3d(tmp_path)
    np.testing.assert_allclose(raw.scale, 1.7)
    centre = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
    depth = float((R @ centre + t)[2])
    assert estimate_metric_scale(raw, reference_depth=depth) == pytest.approx(0.42, rel=1e-6)
    diameter = float(np.linalg.norm([0.06, 0.04, 0.10]))
    assert mesh_diameter(mesh.vertices) == pytest.approx(diameter)
    assert estimate_metric_scale(raw, reference_diameter=diameter) == pytest.approx(0.42, rel=1e-6)
    with pytest.raises(ValueError, match="exactly one"):
        estimate_metric_scale(raw)
    obj = load_sam3d(tmp_path, metric_scale=estimate_metric_scale(raw, reference_depth=depth))
    np.testing.assert_allclose(obj.mesh.vertices, mesh.vertices, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(obj.t, t, rtol=1e-6)


def test_ply_mesh_in_local_frame(tmp_path):
    mesh = metric_mesh()
    R, t = random_pose(7)
    write_sam3d(tmp_path, mesh, R, t, 1.0, mesh_name="shape.ply")
    raw = read_sam3d(tmp_path)
    doc = json.loads((tmp_path / "pose.json").read_text())
    trimesh.Trimesh(raw.vertices_local, raw.faces, process=False).export(tmp_path / "local.obj")
    doc.update(mesh="local.obj", mesh_frame="local")
    (tmp_path / "pose.json").write_text(json.dumps(doc))
    np.testing.assert_allclose(load_sam3d(tmp_path).mesh.vertices, mesh.vertices, rtol=1e-6, atol=1e-7)


def _write(tmp_path: Path, **changes) -> Path:
    write_sam3d(tmp_path, metric_mesh(), *random_pose(3), 1.0)
    doc = json.loads((tmp_path / "pose.json").read_text())
    for key, value in changes.items():
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    (tmp_path / "pose.json").write_text(json.dumps(doc))
    return tmp_path


@pytest.mark.parametrize(("changes", "message"), [
    ({"rotation_wxyz": None, "scale": None}, r"pose\.json: missing keys rotation_wxyz, scale$"),
    ({"rotation_wxyz": [1, 0, 0, 0, 0]}, r"rotation_wxyz has shape \(5,\), expected \(4,\) or \(1, 4\)$"),
    ({"rotation_wxyz": [2, 0, 0, 0]}, r"rotation_wxyz has norm 2, expected a unit quaternion$"),
    ({"translation": [0, "a", 1]}, r"translation must be a \(nested\) list of numbers"),
    ({"translation": [0, float("nan"), 1]}, r"translation contains NaN$"),
    ({"scale": [1, 1]}, r"scale has 2 values, expected 3 \(or 1\)$"),
    ({"scale": [1, -1, 1]}, r"scale must be positive"),
    ({"camera": "opencv"}, r"camera is 'opencv'; only 'pytorch3d'"),
    ({"mesh_frame": "blender"}, r"mesh_frame is 'blender', expected 'glb' or 'local'$"),
    ({"metric_scale": 0}, r"metric_scale must be positive"),
    ({"frame_idx": -1}, r"frame_idx must be a non-negative integer, got -1$"),
    ({"mesh": "gone.glb"}, r"gone\.glb: no such mesh file \(named by pose\.json\)$"),
])
def test_bad_pose_json(tmp_path, changes, message):
    path = _write(tmp_path, **changes)
    with pytest.raises(FormatError, match=message) as err:
        load_sam3d(path)
    assert str(err.value).startswith(str(tmp_path)) and "\n" not in str(err.value)


def test_bad_files(tmp_path):
    with pytest.raises(FormatError, match=r"pose\.json: no such file$"):
        load_sam3d(tmp_path)  # an empty directory
    with pytest.raises(FormatError, match=r"missing: no such directory$"):
        load_sam3d(tmp_path / "missing")
    (tmp_path / "pose.json").write_text('{"rotation_wxyz": [1, 0, 0, 0], "translation": }')
    with pytest.raises(FormatError, match=r"pose\.json: not valid JSON: Expecting value at line 1 column 48"):
        load_sam3d(tmp_path)
    (tmp_path / "pose.json").write_text("[1, 2]")
    with pytest.raises(FormatError, match=r"pose\.json: expected a JSON object, got list$"):
        load_sam3d(tmp_path)
    _write(tmp_path)
    data = (tmp_path / "mesh.glb").read_bytes()
    (tmp_path / "mesh.glb").write_bytes(data[: len(data) // 3])
    with pytest.raises(FormatError, match=r"mesh\.glb: cannot read mesh"):
        load_sam3d(tmp_path)


def test_writer_rejects_bad_pose(tmp_path):
    with pytest.raises(FormatError, match="R_obj2cv is not a rotation"):
        write_sam3d(tmp_path / "o", metric_mesh(), np.eye(3) * 2, np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="scale_local_to_metric"):
        write_sam3d(tmp_path / "o", metric_mesh(), np.eye(3), np.zeros(3), 0.0)
    assert not (tmp_path / "o").exists()

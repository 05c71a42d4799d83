"""Loading object meshes from OBJ/PLY/GLB files, units and scale, bad files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.geometry.shapes import box_mesh, mug_mesh


@pytest.mark.parametrize("suffix", ["obj", "ply", "glb", "stl"])
def test_load_formats(tmp_path, suffix):
    mesh = mug_mesh(sections=24)
    path = tmp_path / f"mug.{suffix}"
    mesh.export(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a metric mesh gives no unit warning
        model = ObjectModel.from_file(path)
    assert model.mesh.is_watertight
    assert model.name == str(path)
    np.testing.assert_allclose(model.mesh.bounds, mesh.bounds, atol=1e-6)
    assert model.mesh.volume == pytest.approx(mesh.volume, rel=1e-5)


def test_glb_scene_with_uv_seams_is_flattened(tmp_path):
    box = box_mesh()
    # a textured box: every face corner gets its own vertex and UV, as exporters write seams
    soup = trimesh.Trimesh(
        box.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False
    )
    soup.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).random((36, 2)))
    moved = box_mesh((0.02, 0.02, 0.02))
    moved.apply_translation([0.2, 0.0, 0.0])
    path = tmp_path / "scene.glb"
    trimesh.Scene([soup, moved]).export(path)
    model = ObjectModel.from_file(path)
    assert model.mesh.is_watertight and model.repair_report.bodies == 2
    assert model.mesh.bounds[1, 0] == pytest.approx(0.21)


def test_millimetre_mesh_warns_with_suggested_scale(tmp_path):
    path = tmp_path / "box_mm.obj"
    box_mesh((60.0, 80.0, 100.0)).export(path)
    with pytest.warns(UserWarning, match="box_mm.obj") as record:
        ObjectModel.from_file(path, sdf_config=None)
    message = str(record[0].message)
    assert "mm" in message and "scale=0.001" in message
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = ObjectModel.from_file(path, scale=0.001)
    np.testing.assert_allclose(model.mesh.extents, [0.06, 0.08, 0.10], atol=1e-9)


def test_centimetre_mesh_warns(tmp_path):
    path = tmp_path / "box_cm.ply"
    box_mesh((6.0, 8.0, 10.0)).export(path)
    with pytest.warns(UserWarning, match=r"likely in cm.*scale=0.01"):
        ObjectModel.from_file(path)
    model = ObjectModel.from_file(path, scale="cm")
    np.testing.assert_allclose(model.mesh.extents, [0.06, 0.08, 0.10], atol=1e-9)


def test_bad_files_give_one_line_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.obj"):
        ObjectModel.from_file(tmp_path / "missing.obj")
    text = tmp_path / "mesh.txt"
    text.write_text("hello")
    with pytest.raises(ValueError, match="unsupported mesh type"):
        ObjectModel.from_file(text)
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(cloud)
    with pytest.raises(ValueError, match="cloud.ply: file holds no triangles"):
        ObjectModel.from_file(cloud)
    broken = tmp_path / "broken.glb"
    broken.write_bytes(b"definitely not a glb file")
    with pytest.raises(ValueError, match="broken.glb") as info:
        ObjectModel.from_file(broken)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="unknown unit"):
        ObjectModel.from_trimesh(box_mesh(), scale="inch")
    with pytest.raises(ValueError, match="positive"):
        ObjectModel.from_trimesh(box_mesh(), scale=-1.0)

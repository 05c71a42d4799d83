"""Convex decomposition (CoACD) for MuJoCo and its file cache."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from c2dex_flow.geometry import (
    ConvexDecompositionConfig,
    ObjectModel,
    read_convex_parts,
    write_convex_parts,
)
from c2dex_flow.geometry.shapes import mug_mesh

FAST = ConvexDecompositionConfig(
    threshold=0.1, resolution=1000, preprocess_resolution=30, mcts_nodes=10, mcts_iterations=50
)


@pytest.fixture(scope="module")
def mug_parts() -> tuple[ObjectModel, list[trimesh.Trimesh]]:
    model = ObjectModel.from_trimesh(mug_mesh(), name="mug")
    return model, model.convex_decomposition(FAST, seed=3)


def test_parts_are_convex_and_cover_the_mesh(mug_parts):
    model, parts = mug_parts
    assert len(parts) >= 2  # the handle cannot share the body's hull
    for part in parts:
        assert part.is_watertight and part.is_convex and part.volume > 0
        assert len(part.vertices) <= FAST.max_ch_vertex
    union = trimesh.boolean.union(parts, engine="manifold")
    assert union.volume == pytest.approx(model.mesh.volume, rel=0.1)
    assert model.mesh.convex_hull.volume > 1.1 * model.mesh.volume  # the mug is not convex


def test_decomposition_is_deterministic(mug_parts):
    model, parts = mug_parts
    again = model.convex_decomposition(FAST, seed=3)
    assert len(again) == len(parts)
    for first, second in zip(parts, again, strict=True):
        assert np.array_equal(first.vertices, second.vertices)
        assert np.array_equal(first.faces, second.faces)


@pytest.mark.parametrize("file_format", ["stl", "obj"])
def test_parts_round_trip_through_files(tmp_path, mug_parts, file_format):
    _, parts = mug_parts
    paths = write_convex_parts(parts, tmp_path / "parts", file_format=file_format)
    assert [p.name for p in paths] == [f"part_{i:03d}.{file_format}" for i in range(len(parts))]
    loaded = read_convex_parts(tmp_path / "parts")
    assert len(loaded) == len(parts)
    for original, back in zip(parts, loaded, strict=True):
        assert back.is_convex
        assert back.volume == pytest.approx(original.volume, rel=1e-5)
        np.testing.assert_allclose(back.bounds, original.bounds, atol=1e-6)


def test_reading_a_missing_or_empty_directory_fails(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        read_convex_parts(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty"):
        read_convex_parts(tmp_path / "empty")


def test_mujoco_loads_the_written_parts(tmp_path, mug_parts):
    mujoco = pytest.importorskip("mujoco")
    _, parts = mug_parts
    paths = write_convex_parts(parts, tmp_path / "parts")
    assets = "".join(f'<mesh name="p{i}" file="{p}"/>' for i, p in enumerate(paths))
    geoms = "".join(f'<geom type="mesh" mesh="p{i}"/>' for i in range(len(paths)))
    xml = (
        f"<mujoco><asset>{assets}</asset><worldbody>"
        f'<body name="mug"><freejoint/>{geoms}</body></worldbody></mujoco>'
    )
    sim = mujoco.MjModel.from_xml_string(xml)
    assert sim.ngeom == len(parts)
    # MuJoCo's mass with unit density is the parts' summed volume
    assert sim.body_mass[1] == pytest.approx(sum(p.volume for p in parts) * 1000.0, rel=1e-3)

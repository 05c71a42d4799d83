"""Reading triangle meshes from OBJ, PLY, GLB/glTF, STL and OFF files with trimesh."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import trimesh

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")


def load_mesh_file(path: str | Path) -> trimesh.Trimesh:
    """Load a file as one triangle mesh (scenes are flattened with their transforms applied).

    Vertices are returned as stored (no merging, no scaling); raise a one-line error naming the
    file when it is missing, of an unknown type, unreadable, or holds no triangles.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"{path}: unsupported mesh type {suffix!r}; use one of {MESH_SUFFIXES}")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for bad files
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(f"{path}: cannot read mesh: {reason}") from exc
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))))
    if not isinstance(loaded, trimesh.Trimesh) or len(faces) == 0:
        raise ValueError(f"{path}: file holds no triangles (a point cloud or empty scene?)")
    return loaded


def mesh_digest(mesh: trimesh.Trimesh) -> str:
    """A content digest (sha256 hex) of the vertices (float64) and faces (int64)."""
    digest = hashlib.sha256()
    for array in (np.asarray(mesh.vertices, dtype="<f8"), np.asarray(mesh.faces, dtype="<i8")):
        digest.update(str(array.shape).encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()

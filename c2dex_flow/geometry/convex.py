"""Convex decomposition of an object mesh for MuJoCo collision (CoACD), and its file cache.

MuJoCo collides each mesh geom through its convex hull, so a non-convex object needs a set of
convex parts. :func:`convex_decomposition` runs CoACD (deterministic for a given seed);
:func:`write_convex_parts` / :func:`read_convex_parts` store the parts as numbered mesh files
in a directory, which a pipeline task keeps as its artifact and a MuJoCo scene can reference.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

PART_PREFIX = "part_"
PART_FORMATS = ("stl", "obj")


@dataclass(frozen=True)
class ConvexDecompositionConfig:
    """CoACD options (the names are CoACD's ``run_coacd`` arguments)."""

    threshold: float = 0.05
    """Concavity threshold (smaller gives more, tighter parts)."""
    max_convex_hull: int = -1
    """Upper bound on the number of parts (-1: no bound)."""
    preprocess_mode: str = "auto"
    preprocess_resolution: int = 50
    resolution: int = 2000
    mcts_nodes: int = 20
    mcts_iterations: int = 150
    mcts_max_depth: int = 3
    merge: bool = True
    decimate: bool = True
    """Simplify each part to at most ``max_ch_vertex`` vertices."""
    max_ch_vertex: int = 64
    """Vertices per part at most when decimating (keeps MuJoCo's collision hulls small)."""
    seed: int = 0


def convex_decomposition(
    mesh: trimesh.Trimesh, config: ConvexDecompositionConfig | None = None
) -> list[trimesh.Trimesh]:
    """Split a watertight mesh into convex parts (each the convex hull of its CoACD piece)."""
    import coacd

    config = config or ConvexDecompositionConfig()
    coacd.set_log_level("error")
    pieces = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)),
        **asdict(config),
    )
    parts = []
    for vertices, _faces in pieces:
        hull = trimesh.convex.convex_hull(np.asarray(vertices, dtype=np.float64))
        if hull.volume > 0.0:
            parts.append(hull)
    if not parts:
        raise ValueError("convex decomposition produced no part with volume")
    return parts


def write_convex_parts(
    parts: list[trimesh.Trimesh], directory: str | Path, file_format: str = "stl"
) -> list[Path]:
    """Write ``parts`` as ``part_000.<fmt>``, ``part_001.<fmt>``... into ``directory``."""
    if file_format not in PART_FORMATS:
        raise ValueError(f"unknown part format {file_format!r}; use one of {PART_FORMATS}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for index, part in enumerate(parts):
        path = directory / f"{PART_PREFIX}{index:03d}.{file_format}"
        part.export(path, file_type=file_format)
        paths.append(path)
    return paths


def read_convex_parts(directory: str | Path) -> list[trimesh.Trimesh]:
    """Read the parts written by :func:`write_convex_parts`, in order."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory}: no such convex-parts directory")
    paths = sorted(
        p
        for p in directory.iterdir()
        if p.name.startswith(PART_PREFIX) and p.suffix.lstrip(".") in PART_FORMATS
    )
    if not paths:
        raise ValueError(f"{directory}: holds no {PART_PREFIX}*.stl/.obj convex parts")
    parts = []
    for path in paths:
        part = trimesh.load(path, force="mesh")
        if not isinstance(part, trimesh.Trimesh) or len(part.faces) == 0:
            raise ValueError(f"{path}: not a convex part mesh")
        parts.append(part)
    return parts

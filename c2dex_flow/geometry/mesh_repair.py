"""Make a triangle mesh a closed, consistently wound solid with outward normals, or say why not.

Steps, each only when needed: merge duplicate vertices (exactly, then within a small tolerance),
drop degenerate and duplicate faces (a face and its reversed twin, a zero-thickness fin that
decimation leaves behind and that makes its edges non-manifold, cancel), make the winding
consistent, close boundary loops with a fan around the loop centroid, orient every body
outward, and union overlapping bodies with manifold3d. A mesh that is still open,
non-manifold or encloses no volume raises a one-line ``ValueError`` naming the mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh


@dataclass(frozen=True)
class RepairConfig:
    """Options of :func:`repair_mesh`."""

    merge_tolerance: float = 1e-6
    """Second-pass vertex merge tolerance, as a fraction of the bounding-box diagonal."""
    fill_holes: bool = True
    """Close boundary loops (holes) with triangle fans."""
    union_bodies: bool = True
    """Union several overlapping closed bodies into one solid (manifold3d)."""
    min_volume_fraction: float = 1e-6
    """Volume below this fraction of diagonal**3 counts as "encloses no volume"."""


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_mesh` found and changed."""

    was_watertight: bool
    merged_vertices: int = 0
    removed_faces: int = 0
    holes_filled: int = 0
    inverted: bool = False
    bodies: int = 1
    unioned: bool = False

    @property
    def changed(self) -> bool:
        """Whether the geometry or topology was modified beyond vertex merging."""
        return bool(self.removed_faces or self.holes_filled or self.inverted or self.unioned)


def repair_mesh(
    mesh: trimesh.Trimesh, name: str = "<mesh>", config: RepairConfig | None = None
) -> tuple[trimesh.Trimesh, RepairReport]:
    """Return a watertight, outward-oriented copy of ``mesh`` and a report of the repairs."""
    config = config or RepairConfig()
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) == 0:
        raise ValueError(f"{name}: cannot repair mesh: it has no faces")
    if not np.isfinite(vertices).all():
        raise ValueError(f"{name}: cannot repair mesh: vertices contain NaN or infinity")
    work = trimesh.Trimesh(vertices, faces, process=False)
    was_watertight = bool(work.is_watertight and work.is_winding_consistent)
    n_vertices, n_faces = len(work.vertices), len(work.faces)

    work.merge_vertices(merge_tex=True, merge_norm=True)
    _drop_bad_faces(work)
    diagonal = float(np.linalg.norm(work.extents)) if len(work.faces) else 0.0
    if not work.is_watertight and diagonal > 0.0:
        digits = max(0, int(-math.floor(math.log10(config.merge_tolerance * diagonal))))
        work.merge_vertices(merge_tex=True, merge_norm=True, digits_vertex=digits)
        _drop_bad_faces(work)
    if len(work.faces) == 0:
        raise ValueError(f"{name}: cannot repair mesh: every face is degenerate (zero area)")
    merged = n_vertices - len(work.vertices)
    removed = n_faces - len(work.faces)

    trimesh.repair.fix_winding(work)
    open_edges = _count_open_edges(work.faces)
    holes = 0
    if open_edges and config.fill_holes:
        work, holes = fill_holes(work)
    _check_closed(work, name, open_edges)

    with np.errstate(divide="ignore", invalid="ignore"):  # zero-volume meshes are caught below
        volume_before = float(work.volume)
        trimesh.repair.fix_normals(work, multibody=True)
        inverted = bool(np.sign(float(work.volume)) != np.sign(volume_before))
    _check_volume(work, name, open_edges, config)

    bodies = work.split(only_watertight=False)
    unioned = False
    if len(bodies) > 1 and config.union_bodies:
        united = _union(bodies)
        if united is not None:
            work, unioned = united, True
    _check_closed(work, name, open_edges)
    _check_volume(work, name, open_edges, config)
    report = RepairReport(
        was_watertight=was_watertight,
        merged_vertices=merged,
        removed_faces=max(removed, 0),
        holes_filled=holes,
        inverted=inverted,
        bodies=len(bodies),
        unioned=unioned,
    )
    return work, report


def fill_holes(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """Close every boundary loop with a fan around its centroid; return the mesh and loop count.

    New triangles run each boundary edge backwards, so a consistently wound mesh stays so.
    Open chains (boundaries through non-manifold vertices that do not close) are left alone.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    loops = boundary_loops(np.asarray(mesh.faces, dtype=np.int64))
    if not loops:
        return mesh, 0
    new_vertices: list[np.ndarray] = []
    new_faces: list[np.ndarray] = []
    next_index = len(vertices)
    for loop in loops:
        a, b = loop, np.roll(loop, -1)  # directed boundary edges a -> b as in existing faces
        if len(loop) == 3:
            new_faces.append(loop[::-1][None, :])
            continue
        new_vertices.append(vertices[loop].mean(axis=0))
        centre = np.full(len(loop), next_index)
        new_faces.append(np.stack([b, a, centre], axis=1))
        next_index += 1
    if new_vertices:
        vertices = np.vstack([vertices, np.asarray(new_vertices)])
    faces = np.vstack([np.asarray(mesh.faces, dtype=np.int64), *new_faces])
    return trimesh.Trimesh(vertices, faces, process=False), len(loops)


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Closed loops of boundary edges, each as vertex indices in the faces' edge direction."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, inverse, counts = np.unique(
        np.sort(directed, axis=1), axis=0, return_inverse=True, return_counts=True
    )
    boundary = directed[counts[inverse.reshape(-1)] == 1]
    outgoing: dict[int, list[int]] = {}
    for a, b in boundary.tolist():
        outgoing.setdefault(a, []).append(b)
    loops: list[np.ndarray] = []
    for start in sorted(outgoing):
        while outgoing.get(start):
            loop = [start]
            current = outgoing[start].pop()
            while current != start and outgoing.get(current):
                loop.append(current)
                current = outgoing[current].pop()
            if current == start and len(loop) >= 3:
                loops.append(np.asarray(loop, dtype=np.int64))
    return loops


def _count_open_edges(faces: np.ndarray) -> int:
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts != 2).sum())


def _drop_bad_faces(mesh: trimesh.Trimesh) -> None:
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(unique_oriented_faces(np.asarray(mesh.faces, dtype=np.int64)))
    mesh.remove_unreferenced_vertices()


def unique_oriented_faces(faces: np.ndarray) -> np.ndarray:
    """Mask of the faces to keep: one per vertex triple, none where the windings cancel.

    Faces on the same three vertices are grouped. Each counts +1 or -1 by its winding; a group
    whose windings cancel (a face and its reversed twin: a zero-volume fin) is dropped whole,
    otherwise its first face of the surviving winding is kept. trimesh's ``unique_faces`` keeps
    one of the twins, which leaves its edges shared by three faces.
    """
    if len(faces) == 0:
        return np.zeros(0, dtype=bool)
    order = np.argsort(faces, axis=1)
    # the winding's sign: +1 for an even rotation of the sorted triple, -1 for an odd one
    even = np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1]])
    sign = np.where((order[:, None, :] == even[None]).all(axis=2).any(axis=1), 1, -1)
    _, group = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True)
    group = group.reshape(-1)
    net = np.zeros(group.max() + 1, dtype=np.int64)
    np.add.at(net, group, sign)
    survivors = np.flatnonzero(sign == np.sign(net[group]))   # in face order: np.unique keeps the first
    keep = np.zeros(len(faces), dtype=bool)
    keep[survivors[np.unique(group[survivors], return_index=True)[1]]] = True
    return keep


def _check_closed(mesh: trimesh.Trimesh, name: str, open_edges: int) -> None:
    if mesh.is_watertight and mesh.is_winding_consistent:
        return
    left = _count_open_edges(np.asarray(mesh.faces))
    raise ValueError(
        f"{name}: cannot repair mesh: {left} open or non-manifold edges remain "
        f"(of {open_edges} before hole filling); the surface cannot be closed into a solid"
    )


def _check_volume(mesh: trimesh.Trimesh, name: str, open_edges: int, config: RepairConfig) -> None:
    diagonal = float(np.linalg.norm(mesh.extents))
    volume = float(mesh.volume)
    if volume > config.min_volume_fraction * diagonal**3:
        return
    why = f"an open surface ({open_edges} open edges)" if open_edges else "a closed surface"
    raise ValueError(
        f"{name}: cannot repair mesh: {why} that encloses no volume "
        f"({volume:.3g} m^3 for a {diagonal:.3g} m diagonal; a flat or degenerate mesh)"
    )


def _union(bodies: list[trimesh.Trimesh]) -> trimesh.Trimesh | None:
    try:
        united = trimesh.boolean.union(bodies, engine="manifold")
    except Exception:  # manifold3d rejects some inputs; keep the bodies as they are
        return None
    if not isinstance(united, trimesh.Trimesh) or not united.is_watertight or united.volume <= 0:
        return None
    return united


def describe_mesh(mesh: trimesh.Trimesh) -> dict:
    """Cheap diagnostics of a mesh as imported (for the manifest): faces, open edges, bodies."""
    faces = np.asarray(mesh.faces)
    if not len(faces):
        return {"faces": 0, "open_edges": 0, "bodies": 0}
    components = trimesh.graph.connected_components(mesh.face_adjacency, nodes=np.arange(len(faces)),
                                                    min_len=1)
    return {"faces": int(len(faces)), "open_edges": _count_open_edges(faces), "bodies": len(components)}


def repair_summary(report: RepairReport) -> str | None:
    """One line saying what a repair changed (None when the mesh was used as it was)."""
    done = [text for n, text in ((report.holes_filled, f"{report.holes_filled} hole(s) filled"),
                                 (report.removed_faces, f"{report.removed_faces} bad face(s) removed"),
                                 (report.inverted, "orientation flipped"),
                                 (report.unioned, f"{report.bodies} bodies united")) if n]
    if report.bodies > 1 and not report.unioned:
        done.append(f"{report.bodies} separate bodies accepted as they are")
    return ", ".join(done) or None

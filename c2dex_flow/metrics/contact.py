"""Hand–object contact and penetration metrics (docs/metrics.md §Contact)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

CONTACT_THRESHOLD = 0.003  # m: a vertex is in contact when |φ| ≤ this


def to_object_frame(vertices: np.ndarray, object_poses: np.ndarray) -> np.ndarray:
    """(T, V, 3) world vertices in each frame's object frame."""
    R, t = object_poses[:, :3, :3], object_poses[:, :3, 3]
    return np.einsum("tji,tvj->tvi", R, vertices - t[:, None])


def penetration(sdf: np.ndarray, threshold: float = 0.005) -> tuple[float, float]:
    """(max depth over frames, share of frames deeper than `threshold`) from (T, V) signed
    distances (positive outside). Depth of a frame = max over vertices of max(0, −φ)."""
    depth = np.maximum(0.0, -np.asarray(sdf)).max(axis=1) if np.size(sdf) else np.zeros(0)
    if depth.size == 0:
        return 0.0, 0.0
    return float(depth.max()), float((depth > threshold).mean())


def in_contact(sdf: np.ndarray, threshold: float = CONTACT_THRESHOLD) -> np.ndarray:
    """Contact state: the vertex touches (φ ≤ threshold) or is inside the object (φ < 0)."""
    return np.asarray(sdf) <= threshold


def contact_switches(sdf: np.ndarray, threshold: float = CONTACT_THRESHOLD) -> float:
    """Mean over all hand vertices of the number of on/off changes of their contact state
    (`in_contact`) between consecutive frames. The denominator is fixed (every vertex), so a
    trajectory is not rewarded for spreading contact over more vertices."""
    state = in_contact(sdf, threshold)
    if state.size == 0 or len(state) < 2:
        return 0.0
    return float((state[1:] != state[:-1]).sum(axis=0).mean())


def contact_jitter(local_vertices: np.ndarray, segments: Sequence[tuple[int, int]],
                   segment_vertices: Sequence[np.ndarray]) -> float:
    """Mean over (segment, stable vertex) of the RMS distance of the vertex's object-frame
    positions over the segment's frames to their mean: how much a held contact slides."""
    spreads = []
    for (a, b), verts in zip(segments, segment_vertices, strict=True):
        if b - a < 2 or len(verts) == 0:
            continue
        pts = local_vertices[a:b][:, verts]                      # (n, k, 3)
        spreads.append(np.sqrt(((pts - pts.mean(0)) ** 2).sum(-1).mean(0)))
    return float(np.concatenate(spreads).mean()) if spreads else 0.0


def observed_vertices(frame: np.ndarray, vertex: np.ndarray, segments: Sequence[tuple[int, int]],
                      min_count: int = 3, min_length: int = 3) -> list[np.ndarray]:
    """Per segment, the hand vertices with at least `min_count` contact observations in it
    (segments shorter than `min_length` get none): the contacts whose jitter counts. The set
    depends only on the observations, so every stage and variant is scored on the same vertices."""
    out = []
    for a, b in segments:
        inside = (frame >= a) & (frame < b)
        if b - a < min_length or not inside.any():
            out.append(np.zeros(0, np.int64))
            continue
        ids, counts = np.unique(vertex[inside], return_counts=True)
        out.append(ids[counts >= min_count])
    return out

"""Stable contacts (paper Sec. III-A, step 3) and the per-frame targets they give.

Per segment and hand vertex, DBSCAN clusters that vertex's canonical (object-frame)
observations; the largest cluster wins (ties: the one DBSCAN labelled first) and its medoid,
the member with the least summed distance to the others, is the vertex's stable contact in
that segment. All noise → no stable contact. Through the object pose of each frame of the
segment the medoid becomes that frame's target x^stab_{t,i}.

**Our option** (`min_support`, off by default): a stable contact also needs its cluster to hold
at least that fraction of the segment's frames. A vertex seen touching in a few frames of a long
segment is otherwise a target in all of them; fed the truth on v3 dev, 0.4 raises target
precision from 0.29 to 0.39 (docs/tuning.md).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.spatial.distance import cdist
from sklearn.cluster import DBSCAN

from c2dex_flow.contacts.observe import ContactObservations

# Library defaults (synthhoi-v1 era). The pipeline's values are in pipeline.yaml and were tuned on
# the dev set of docs/tuning.md (there: eps 0.02).
EPS = 0.01  # m, DBSCAN neighbourhood radius
MIN_SAMPLES = 5  # observations (the point itself included) that make a core point


@dataclass
class StableContacts:
    """One row per (segment, hand vertex) with a stable contact."""

    segment: np.ndarray  # (M,) int64 index into the segment list
    vertex: np.ndarray  # (M,) int64 hand vertex
    point_canonical: np.ndarray  # (M, 3) the medoid, object frame
    support: np.ndarray  # (M,) int64 size of the dominant cluster
    spread: np.ndarray  # (M,) mean distance of the cluster's members to the medoid (m)

    def __len__(self) -> int:
        return len(self.segment)

    @classmethod
    def empty(cls) -> StableContacts:
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, np.int64),
                   np.zeros(0))

    def columns(self) -> dict[str, np.ndarray]:
        """The arrays by name (a table's columns)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_columns(cls, columns: dict[str, np.ndarray]) -> StableContacts:
        return cls(
            segment=np.asarray(columns["segment"], np.int64).reshape(-1),
            vertex=np.asarray(columns["vertex"], np.int64).reshape(-1),
            point_canonical=np.asarray(columns["point_canonical"], np.float64).reshape(-1, 3),
            support=np.asarray(columns["support"], np.int64).reshape(-1),
            spread=np.asarray(columns["spread"], np.float64).reshape(-1),
        )


def _segment_of_frame(segments: list[tuple[int, int]], n_frames: int) -> np.ndarray:
    """(n_frames,) segment index of every frame, −1 outside all segments."""
    out = np.full(n_frames, -1, np.int64)
    for k, (a, b) in enumerate(segments):
        if not 0 <= a < b:
            raise ValueError(f"segment {k} = [{a}, {b}) is not a non-empty range of frames")
        if (out[a:b] >= 0).any():
            raise ValueError(f"segment {k} = [{a}, {b}) overlaps an earlier segment")
        out[a:b] = k
    return out


def dominant_medoid(points: np.ndarray, eps: float, min_samples: int) -> tuple[int, int, float] | None:
    """(medoid index into `points`, cluster size, spread) of the largest DBSCAN cluster, or None.

    DBSCAN runs on the precomputed distance matrix, which the medoid reuses (a group is at
    most a segment's frames, so the matrix is small; and this avoids the per-call OpenMP
    start-up of scikit-learn's neighbour search, which dominates on small groups).
    """
    if len(points) < min_samples:  # no point can be a core point
        return None
    dist = cdist(points, points)
    labels = DBSCAN(eps=eps, min_samples=min_samples, metric="precomputed").fit(dist).labels_
    if not (labels >= 0).any():
        return None
    members = np.flatnonzero(labels == int(np.argmax(np.bincount(labels[labels >= 0]))))  # ties: first
    within = dist[np.ix_(members, members)]
    best = int(np.argmin(within.sum(axis=1)))
    return int(members[best]), len(members), float(within[best].mean())


def stable_contacts(
    obs: ContactObservations,
    segments: list[tuple[int, int]],
    eps: float = EPS,
    min_samples: int = MIN_SAMPLES,
    min_support: float = 0.0,
) -> StableContacts:
    """Stable contacts of every (segment, vertex) whose observations form a DBSCAN cluster
    (holding at least `min_support` of the segment's frames; module docstring).

    Observations in frames outside every segment are ignored. Rows are sorted by segment,
    then vertex.
    """
    if eps <= 0 or min_samples < 1:
        raise ValueError(f"need eps > 0 and min_samples >= 1, got eps={eps}, min_samples={min_samples}")
    if not 0.0 <= min_support <= 1.0:
        raise ValueError(f"min_support is a fraction of a segment's frames in [0, 1], got {min_support}")
    if not len(obs) or not segments:
        return StableContacts.empty()
    n_frames = max(max(b for _, b in segments), int(obs.frame.max()) + 1)
    seg = _segment_of_frame(segments, n_frames)[obs.frame]
    inside = np.flatnonzero(seg >= 0)
    order = inside[np.lexsort((obs.vertex[inside], seg[inside]))]
    key_seg, key_vert = seg[order], obs.vertex[order]
    new = np.ones(len(order), bool)
    new[1:] = (key_seg[1:] != key_seg[:-1]) | (key_vert[1:] != key_vert[:-1])
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(order))
    rows = []
    for a, b in zip(starts, ends, strict=True):
        if b - a < min_samples:
            continue
        group = order[a:b]
        found = dominant_medoid(obs.point_canonical[group], eps, min_samples)
        start, end = segments[key_seg[a]]
        if found is not None and found[1] >= min_support * (end - start):
            i, size, spread = found
            rows.append((key_seg[a], key_vert[a], group[i], size, spread))
    if not rows:
        return StableContacts.empty()
    s, v, idx, size, spread = (np.array(c) for c in zip(*rows, strict=True))
    return StableContacts(s.astype(np.int64), v.astype(np.int64), obs.point_canonical[idx].copy(),
                          size.astype(np.int64), spread.astype(np.float64))


def _to_world(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.einsum("nij,nj->ni", poses[:, :3, :3], points) + poses[:, :3, 3]


def frame_targets(
    stable: StableContacts, segments: list[tuple[int, int]], object_poses: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame (K,), vertex (K,), target_world (K, 3)): every stable contact in every frame of its
    segment, its medoid moved by that frame's object → world pose. Sorted by frame, then vertex."""
    P = np.asarray(object_poses, np.float64)
    if not len(stable):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    bounds = np.asarray(segments, np.int64).reshape(-1, 2)
    if bounds[:, 1].max() > len(P):
        raise ValueError(f"segments reach frame {bounds[:, 1].max()}, object_poses has {len(P)} frames")
    a, b = bounds[stable.segment, 0], bounds[stable.segment, 1]
    length = b - a
    row = np.repeat(np.arange(len(stable)), length)
    frame = np.repeat(a, length) + (np.arange(len(row)) - np.repeat(np.cumsum(length) - length, length))
    order = np.lexsort((stable.vertex[row], frame))
    frame, row = frame[order], row[order]
    return frame, stable.vertex[row].copy(), _to_world(P[frame], stable.point_canonical[row])


def framewise_targets(
    obs: ContactObservations, object_poses: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame, vertex, target_world) straight from the observations (`contacts.stabilize: false`,
    the paper's "w/o CC"): each canonical hit moved by its own frame's object pose."""
    P = np.asarray(object_poses, np.float64)
    if not len(obs):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    if obs.frame.max() >= len(P):
        raise ValueError(f"observations reach frame {obs.frame.max()}, object_poses has {len(P)} frames")
    order = np.lexsort((obs.vertex, obs.frame))
    frame = obs.frame[order]
    return frame, obs.vertex[order].copy(), _to_world(P[frame], obs.point_canonical[order])

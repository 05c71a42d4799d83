"""Collision proxies: primitives → capsules → spheres, and the self-collision pair list.

Every primitive becomes one or more capsules in its link frame (box: parallel capsules of the
box's smallest half extent; cylinder: a capsule, or chords for a flat disc; mesh: the covering
capsule along the principal axis). Capsules are sampled into overlapping spheres (spacing =
`spacing` × radius) for differentiable distance queries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import torch

from .description import Geometry, HandDescription


@dataclass(frozen=True)
class Capsule:
    """Segment p0–p1 (link frame) swept by a sphere of `radius`; p0 == p1 is a sphere."""

    link: str
    p0: tuple[float, float, float]
    p1: tuple[float, float, float]
    radius: float


def _segment(origin: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[tuple, tuple]:
    pa = origin[:3, :3] @ a + origin[:3, 3]
    pb = origin[:3, :3] @ b + origin[:3, 3]
    return tuple(float(v) for v in pa), tuple(float(v) for v in pb)


def _box_capsules(link: str, g: Geometry) -> list[Capsule]:
    half = np.asarray(g.size, dtype=float)
    order = np.argsort(half)
    thin, mid, long_ = order
    r = float(half[thin])
    n_mid = max(1, math.ceil((2 * (half[mid] - r)) / r - 1e-9) + 1)
    out = []
    for c in np.linspace(-(half[mid] - r), half[mid] - r, n_mid):
        a, b = np.zeros(3), np.zeros(3)
        a[mid] = b[mid] = c
        a[long_], b[long_] = -(half[long_] - r), half[long_] - r
        out.append(Capsule(link, *_segment(g.origin, a, b), r))
    return out


def _cylinder_capsules(link: str, g: Geometry) -> list[Capsule]:
    r, h = g.size
    if h >= r:
        return [Capsule(link, *_segment(g.origin, np.array([0, 0, -(h - r)]),
                                        np.array([0, 0, h - r])), r)]
    n = max(1, math.ceil(2 * (r - h) / h - 1e-9) + 1)
    out = []
    for y in np.linspace(-(r - h), r - h, n):
        half_chord = max(math.sqrt(max(r * r - y * y, 0.0)) - h, 0.0)
        out.append(Capsule(link, *_segment(g.origin, np.array([-half_chord, y, 0.0]),
                                           np.array([half_chord, y, 0.0])), h))
    return out


def covering_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The capsule along the principal axis of `points` (N, 3) that contains all of them."""
    centre = points.mean(axis=0)
    rel = points - centre
    axis = np.linalg.svd(rel, full_matrices=False)[2][0]
    s = rel @ axis
    d = np.linalg.norm(rel - s[:, None] * axis, axis=1)
    r = float(d.max())
    # point i is covered by segment [lo, hi] iff lo ≤ s_i + reach_i and hi ≥ s_i − reach_i
    reach = np.sqrt(np.maximum(r * r - d * d, 0.0))
    lo, hi = float(np.min(s + reach)), float(np.max(s - reach))
    if lo > hi:  # a sphere suffices: any centre in [hi, lo] covers every point
        lo = hi = 0.5 * (lo + hi)
    return centre + lo * axis, centre + hi * axis, r


def geometry_capsules(link: str, g: Geometry) -> list[Capsule]:
    """Capsules that approximate one primitive (in the link frame)."""
    if g.kind == "box":
        return _box_capsules(link, g)
    if g.kind == "sphere":
        p = tuple(float(v) for v in g.origin[:3, 3])
        return [Capsule(link, p, p, float(g.size[0]))]
    if g.kind == "capsule":
        r, h = g.size
        return [Capsule(link, *_segment(g.origin, np.array([0, 0, -h]), np.array([0, 0, h])),
                        float(r))]
    if g.kind == "cylinder":
        return _cylinder_capsules(link, g)
    if g.vertices is None or len(g.vertices) < 2:
        return []
    verts = g.vertices @ g.origin[:3, :3].T + g.origin[:3, 3]
    p0, p1, r = covering_capsule(verts)
    return [Capsule(link, tuple(map(float, p0)), tuple(map(float, p1)), r)]


def description_capsules(desc: HandDescription, skip: Iterable[str] = ()) -> list[Capsule]:
    """Capsules for every collision primitive of a description, except geometries in `skip`."""
    skip = set(skip)
    return [c for link in desc.links for g in link.collisions if g.name not in skip
            for c in geometry_capsules(link.name, g)]


@dataclass(frozen=True)
class SphereSet:
    """Spheres in link frames: link index per sphere, centres (S, 3), radii (S,)."""

    link_index: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    capsule_index: np.ndarray


def capsule_spheres(capsules: list[Capsule], link_names: list[str],
                    spacing: float = 1.0) -> SphereSet:
    """Sample each capsule into spheres no further apart than `spacing` × radius."""
    pos = {n: i for i, n in enumerate(link_names)}
    li, cs, rs, ci = [], [], [], []
    for k, cap in enumerate(capsules):
        p0, p1 = np.asarray(cap.p0), np.asarray(cap.p1)
        length = float(np.linalg.norm(p1 - p0))
        n = 1 if length < 1e-9 else math.ceil(length / (spacing * cap.radius) - 1e-9) + 1
        for t in np.linspace(0.0, 1.0, n) if n > 1 else [0.5]:
            li.append(pos[cap.link])
            cs.append(p0 + t * (p1 - p0))
            rs.append(cap.radius)
            ci.append(k)
    return SphereSet(np.array(li, dtype=np.int64), np.array(cs).reshape(-1, 3),
                     np.array(rs), np.array(ci, dtype=np.int64))


def rigid_groups(desc: HandDescription) -> dict[str, str]:
    """Each link → the first link at or above it whose parent joint is movable (or the root)."""
    out: dict[str, str] = {}
    for name in desc.iter_links():
        joint = desc.parent_joint(name)
        out[name] = name if joint is None or joint.movable else out[joint.parent]
    return out


def adjacent_link_pairs(desc: HandDescription, with_geometry: set[str]) -> set[frozenset[str]]:
    """Pairs that never move apart (same rigid group) or are geometric neighbours (a link and
    its nearest ancestor that carries geometry)."""
    groups = rigid_groups(desc)
    out: set[frozenset[str]] = set()
    names = sorted(with_geometry)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if groups[a] == groups[b]:
                out.add(frozenset((a, b)))
        anc = next((x for x in desc.ancestors(a) if x in with_geometry), None)
        if anc is not None:
            out.add(frozenset((a, anc)))
    return out


def overlapping_link_pairs(spheres: SphereSet, world_centres: np.ndarray,
                           link_names: list[str], margin: float = 0.0) -> set[frozenset[str]]:
    """Link pairs whose spheres overlap at one configuration (centres in a common frame)."""
    d = np.linalg.norm(world_centres[:, None] - world_centres[None], axis=-1)
    hit = d < spheres.radii[:, None] + spheres.radii[None] + margin
    li = spheres.link_index
    ii, jj = np.nonzero(np.triu(hit & (li[:, None] != li[None]), 1))
    return {frozenset((link_names[li[i]], link_names[li[j]])) for i, j in zip(ii, jj, strict=True)}


def sphere_pairs(spheres: SphereSet, link_names: list[str],
                 link_pairs: set[frozenset[str]]) -> np.ndarray:
    """(P, 2) sphere index pairs belonging to the allowed link pairs (i < j)."""
    li = spheres.link_index
    allowed = np.zeros((len(link_names), len(link_names)), dtype=bool)
    pos = {n: i for i, n in enumerate(link_names)}
    for pair in link_pairs:
        a, b = sorted(pos[n] for n in pair)
        allowed[a, b] = allowed[b, a] = True
    mask = np.triu(allowed[li[:, None], li[None]], 1)
    return np.argwhere(mask).astype(np.int64)


def reachable_pairs(pairs: np.ndarray, radii: np.ndarray, centres_at: Callable,
                    limits: np.ndarray, margin: float = 0.01, samples: int = 2048,
                    seed: int = 0, chunk: int = 256) -> np.ndarray:
    """Keep the sphere pairs that come within `margin` of touching somewhere in the joint
    range, judged on `samples` seeded configurations (uniform, with 30 % of coordinates at a
    limit). `centres_at(q)` maps actuated vectors (N, n) to sphere centres, a torch tensor
    (N, S, 3)."""
    if len(pairs) == 0:
        return pairs
    rng = np.random.default_rng(seed)
    lo, hi = limits[:, 0], limits[:, 1]
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    u = rng.uniform(size=(samples, len(lo)))
    at_limit = rng.uniform(size=u.shape) < 0.3
    u = np.where(at_limit, rng.integers(0, 2, size=u.shape), u)
    q = torch.as_tensor(lo + u * (hi - lo), dtype=torch.float32)
    i, j = torch.as_tensor(pairs[:, 0]), torch.as_tensor(pairs[:, 1])
    reach = torch.as_tensor((radii[pairs[:, 0]] + radii[pairs[:, 1]] + margin) ** 2,
                            dtype=torch.float32)
    keep = torch.zeros(len(pairs), dtype=torch.bool)
    with torch.no_grad():
        for start in range(0, samples, chunk):
            c = centres_at(q[start:start + chunk])
            d2 = (c[:, i] - c[:, j]).square().sum(-1).amin(0)
            keep |= d2 < reach
    return pairs[keep.numpy()]

"""YCB-like objects with the real objects' sizes, as watertight meshes resting on z = 0.

Sizes in metres follow the YCB object set (Calli et al. 2015, object table; rounded to the
millimetre). Shapes are simplified (a mustard bottle is a rounded box with a neck, a mug is a
cylinder shell with a handle) but closed, so signed distances and contacts are well defined.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    kind: str                      # box | cylinder | bottle | mug | sphere | bowl
    size: tuple[float, ...]        # box: (x, y, z); cylinder: (diameter, height); sphere: (diameter,)
    color: tuple[float, float, float]  # BGR in [0, 1]
    mass: float                    # kg


CATALOG: dict[str, ObjectSpec] = {s.name: s for s in (
    ObjectSpec("003_cracker_box", "box", (0.060, 0.158, 0.210), (0.15, 0.25, 0.85), 0.411),
    ObjectSpec("004_sugar_box", "box", (0.038, 0.089, 0.175), (0.30, 0.80, 0.90), 0.514),
    ObjectSpec("005_tomato_soup_can", "cylinder", (0.066, 0.101), (0.20, 0.20, 0.80), 0.349),
    ObjectSpec("006_mustard_bottle", "bottle", (0.050, 0.085, 0.175), (0.10, 0.80, 0.95), 0.603),
    ObjectSpec("010_potted_meat_can", "box", (0.050, 0.097, 0.082), (0.70, 0.40, 0.20), 0.370),
    ObjectSpec("025_mug", "mug", (0.080, 0.082), (0.25, 0.30, 0.75), 0.118),
    ObjectSpec("024_bowl", "bowl", (0.159, 0.053), (0.20, 0.35, 0.80), 0.147),
    ObjectSpec("055_baseball", "sphere", (0.073,), (0.85, 0.85, 0.85), 0.148),
    ObjectSpec("056_tennis_ball", "sphere", (0.065,), (0.20, 0.85, 0.75), 0.058),
    ObjectSpec("061_foam_brick", "box", (0.050, 0.075, 0.050), (0.20, 0.20, 0.75), 0.028),
)}


def _rounded_box(size: tuple[float, ...], radius: float) -> trimesh.Trimesh:
    """A box with rounded vertical edges (Minkowski-like, via a convex hull of cylinders)."""
    x, y, z = size
    r = min(radius, x / 2 - 1e-3, y / 2 - 1e-3)
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            c = trimesh.creation.cylinder(radius=r, height=z, sections=16)
            c.apply_translation([sx * (x / 2 - r), sy * (y / 2 - r), 0])
            pts.append(c.vertices)
    return trimesh.convex.convex_hull(np.concatenate(pts))


def _union(a: trimesh.Trimesh, b: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.union([a, b], engine="manifold")


def _difference(a: trimesh.Trimesh, b: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([a, b], engine="manifold")


def _box(s: ObjectSpec) -> trimesh.Trimesh:
    return trimesh.creation.box(s.size)


def _cylinder(s: ObjectSpec) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=s.size[0] / 2, height=s.size[1], sections=48)


def _sphere(s: ObjectSpec) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3, radius=s.size[0] / 2)


def _bottle(s: ObjectSpec) -> trimesh.Trimesh:
    x, y, z = s.size
    body = _rounded_box((x, y, 0.8 * z), 0.018)
    body.apply_translation([0, 0, -0.1 * z])
    neck = trimesh.creation.cylinder(radius=0.012, height=0.25 * z, sections=24)
    neck.apply_translation([0, 0, 0.375 * z])
    return _union(body, neck)


def _mug(s: ObjectSpec) -> trimesh.Trimesh:
    d, h = s.size
    outer = trimesh.creation.cylinder(radius=d / 2, height=h, sections=48)
    inner = trimesh.creation.cylinder(radius=d / 2 - 0.005, height=h, sections=48)
    inner.apply_translation([0, 0, 0.006])  # a 6 mm bottom
    cup = _difference(outer, inner)
    handle = trimesh.creation.torus(major_radius=0.024, minor_radius=0.006, major_sections=32,
                                    minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([d / 2 + 0.012, 0, 0])
    return _union(cup, _difference(handle, outer))


def _bowl(s: ObjectSpec) -> trimesh.Trimesh:
    d, h = s.size
    r = d / 2
    outer = trimesh.creation.icosphere(subdivisions=4, radius=r)
    inner = trimesh.creation.icosphere(subdivisions=4, radius=r - 0.004)
    shell = _difference(outer, inner)
    cut = trimesh.creation.box((d * 2, d * 2, 2 * r))
    cut.apply_translation([0, 0, h - 2 * r])  # spans z ∈ [h − 3r, h − r]: the bottom h of the sphere
    bowl = trimesh.boolean.intersection([shell, cut], engine="manifold")
    return bowl


_BUILDERS: dict[str, Callable[[ObjectSpec], trimesh.Trimesh]] = {
    "box": _box, "cylinder": _cylinder, "sphere": _sphere, "bottle": _bottle, "mug": _mug,
    "bowl": _bowl,
}


def object_mesh(name: str) -> trimesh.Trimesh:
    """The object's watertight mesh, in metres, centred in x/y, resting on z = 0."""
    if name not in CATALOG:
        raise KeyError(f"unknown object '{name}' (known: {', '.join(sorted(CATALOG))})")
    spec = CATALOG[name]
    mesh = _BUILDERS[spec.kind](spec)
    mesh.merge_vertices()
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    if not mesh.is_watertight:
        raise RuntimeError(f"object '{name}': generated mesh is not watertight")
    return mesh

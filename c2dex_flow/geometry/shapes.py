"""Watertight YCB-like meshes in metres: a box, a can and a mug (for tests and synthetic data)."""

from __future__ import annotations

import numpy as np
import trimesh


def box_mesh(extents: tuple[float, float, float] = (0.06, 0.08, 0.10)) -> trimesh.Trimesh:
    """An axis-aligned box centred at the origin."""
    return trimesh.creation.box(extents=extents)


def can_mesh(radius: float = 0.033, height: float = 0.12, sections: int = 64) -> trimesh.Trimesh:
    """A closed cylinder along z, centred at the origin."""
    return trimesh.creation.cylinder(radius=radius, height=height, sections=sections)


def mug_mesh(
    radius: float = 0.04,
    height: float = 0.10,
    handle_radius: float = 0.03,
    handle_thickness: float = 0.007,
    sections: int = 48,
) -> trimesh.Trimesh:
    """A solid cylinder along z with a ring handle on its +x side, unioned with manifold3d."""
    body = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    handle = trimesh.creation.torus(
        major_radius=handle_radius,
        minor_radius=handle_thickness,
        major_sections=sections,
        minor_sections=max(8, sections // 3),
    )
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2.0, [1.0, 0.0, 0.0]))
    handle.apply_translation([radius + handle_radius * 0.15, 0.0, 0.0])
    return trimesh.boolean.union([body, handle], engine="manifold")

"""Mass properties of collision primitives (uniform density), for descriptions we author."""

from __future__ import annotations

import math

import numpy as np

from .description import Geometry, Inertial


def _primitive(g: Geometry, density: float) -> tuple[float, np.ndarray]:
    """Mass and inertia about the primitive's centre, in the primitive's frame."""
    if g.kind == "box":
        a, b, c = (2 * s for s in g.size)
        m = density * a * b * c
        return m, np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * m / 12.0
    if g.kind == "sphere":
        r = g.size[0]
        m = density * 4.0 / 3.0 * math.pi * r**3
        return m, np.eye(3) * 0.4 * m * r * r
    r, h = g.size
    length = 2 * h
    m_cyl = density * math.pi * r * r * length
    if g.kind == "cylinder":
        ixx = m_cyl * (3 * r * r + length * length) / 12.0
        return m_cyl, np.diag([ixx, ixx, 0.5 * m_cyl * r * r])
    m_sph = density * 4.0 / 3.0 * math.pi * r**3
    ixx = (m_cyl * (length**2 / 12.0 + r * r / 4.0)
           + m_sph * (0.4 * r * r + length**2 / 4.0 + 3.0 * length * r / 8.0))
    izz = 0.5 * m_cyl * r * r + 0.4 * m_sph * r * r
    return m_cyl + m_sph, np.diag([ixx, ixx, izz])


def primitives_inertial(geoms: list[Geometry], density: float) -> Inertial | None:
    """Combined mass, centre of mass and inertia (about the COM) of box/sphere/capsule/cylinder
    primitives in one link frame; None when there are none."""
    parts = [(g, *_primitive(g, density)) for g in geoms if g.kind != "mesh"]
    if not parts:
        return None
    mass = sum(m for _, m, _ in parts)
    com = sum(m * g.origin[:3, 3] for g, m, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for g, m, i_local in parts:
        rot = g.origin[:3, :3]
        d = g.origin[:3, 3] - com
        inertia += rot @ i_local @ rot.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    return Inertial(mass, com, inertia)

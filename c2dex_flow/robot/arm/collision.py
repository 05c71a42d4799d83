"""Contacts of an arm model from MuJoCo's collision detection, and which ones to ignore.

`query` runs `mj_kinematics` + `mj_collision` on a full qpos and returns the contacts closer
than the geoms' margin (the IK model sets a margin so that near misses are seen too); a contact
with `dist` < 0 is a penetration. `close_pairs` lists the body pairs that the model excludes,
because their collision primitives overlap by construction (neighbours in the kinematic tree).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Contact:
    """One contact: bodies and geoms (ids), signed distance `dist` (m, < 0 = penetration),
    nearest points `p1` on geom1 and `p2` on geom2 and the unit `normal` from geom1 to geom2,
    all in the model's world frame (the robot base)."""

    body1: int
    body2: int
    geom1: int
    geom2: int
    dist: float
    p1: np.ndarray
    p2: np.ndarray
    normal: np.ndarray


def query(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray) -> list[Contact]:
    """Contacts at configuration `qpos` (nq,), within the geoms' margins."""
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    if data.ncon == 0:
        return []
    con = data.contact  # struct of arrays over the ncon contacts
    geoms = np.asarray(con.geom).reshape(-1, 2)
    dist = np.asarray(con.dist).ravel()
    normal = np.asarray(con.frame).reshape(-1, 9)[:, :3]  # MuJoCo: the normal, geom1 → geom2
    pos = np.asarray(con.pos).reshape(-1, 3)
    bodies = model.geom_bodyid[geoms]
    half = 0.5 * dist[:, None] * normal
    return [Contact(int(bodies[i, 0]), int(bodies[i, 1]), int(geoms[i, 0]), int(geoms[i, 1]),
                    float(dist[i]), pos[i] - half[i], pos[i] + half[i], normal[i])
            for i in range(len(dist))]


def tree_distance(model: mujoco.MjModel) -> np.ndarray:
    """(nbody, nbody) number of joints-or-welds between two bodies along the kinematic tree."""
    n = model.nbody
    parent = model.body_parentid
    depth = np.zeros(n, dtype=int)
    for b in range(1, n):
        depth[b] = depth[parent[b]] + 1
    dist = np.zeros((n, n), dtype=int)
    for a in range(n):
        for b in range(a + 1, n):
            x, y, steps = a, b, 0
            while x != y:
                if depth[x] >= depth[y]:
                    x = parent[x]
                else:
                    y = parent[y]
                steps += 1
            dist[a, b] = dist[b, a] = steps
    return dist


def close_pairs(model: mujoco.MjModel, hops: int, distal: Iterable[int] = (),
                distal_hops: int | None = None) -> list[tuple[str, str]]:
    """Body-name pairs at most `hops` apart in the tree, plus pairs of `distal` bodies at most
    `distal_hops` apart. Parent–child pairs are listed too: MuJoCo's own parent filter does not
    apply to bodies welded to the world, which on a fixed-base robot is the whole torso."""
    dist = tree_distance(model)
    distal = set(distal)
    pairs = []
    for a in range(1, model.nbody):
        for b in range(a + 1, model.nbody):
            d = dist[a, b]
            near = d <= hops or (a in distal and b in distal and distal_hops is not None
                                  and d <= distal_hops)
            has_geoms = model.body_geomnum[a] > 0 and model.body_geomnum[b] > 0
            if near and has_geoms:
                pairs.append((model.body(a).name, model.body(b).name))
    return pairs

"""Read a MuJoCo MJCF into a `HandDescription` (kinematics, collision geoms, sites, couplings).

The file is compiled by MuJoCo itself (includes, defaults and orientation conventions resolved),
optionally cut down to one top-level body subtree, and read back from the `MjModel`.
Couplings come from joint equalities and from narrow two-joint fixed tendons (the Shadow hand's
`T_*J1c`): the unactuated joint becomes a mimic of the actuated one, at the band centre.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from .description import Geometry, HandDescription, Joint, Link, Mimic
from .errors import RobotDescriptionError
from .transforms import make_transform, quat_wxyz_matrix

#: A two-joint fixed tendon whose range is narrower than this (in radians of the dependent
#: joint) is read as a coupling.
TENDON_COUPLING_BAND = 0.5


@dataclass(eq=False)
class MjcfSource:
    """A hand read from MJCF: its description, its sites and a standalone MJCF text."""

    description: HandDescription
    sites: dict[str, tuple[str, np.ndarray]]
    actuated: list[str]
    xml: str
    path: Path


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, idx: int) -> str:
    return mujoco.mj_id2name(model, obj, idx) or ""


def load_spec(path: str | Path, root_body: str | None = None) -> mujoco.MjSpec:
    """MjSpec of a file, keeping only `root_body` (a top-level body) in the world, with
    absolute asset directories so that its XML loads from anywhere."""
    path = Path(path).resolve()
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:
        raise RobotDescriptionError(f"{path}: MuJoCo cannot read it ({exc})") from exc
    base = spec.modelfiledir or str(path.parent)
    spec.meshdir = os.path.join(base, spec.meshdir) if spec.meshdir else base
    spec.texturedir = os.path.join(base, spec.texturedir) if spec.texturedir else base
    if root_body is not None:
        tops = list(spec.worldbody.bodies)
        if root_body not in [b.name for b in tops]:
            raise RobotDescriptionError(
                f"{path}: root body {root_body!r} is not a top-level body "
                f"(top-level: {[b.name for b in tops]})"
            )
        for body in tops:
            if body.name != root_body:
                spec.delete(body)
        for elem in [*spec.worldbody.geoms, *spec.worldbody.sites]:
            spec.delete(elem)
    return spec


def _geometries(model: mujoco.MjModel, body: int) -> list[Geometry]:
    out = []
    gt = mujoco.mjtGeom
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or (model.geom_contype[g] == 0
                                            and model.geom_conaffinity[g] == 0):
            continue
        kind = int(model.geom_type[g])
        size = model.geom_size[g]
        origin = make_transform(model.geom_pos[g], quat_wxyz_matrix(model.geom_quat[g]))
        name = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        if kind == int(gt.mjGEOM_BOX):
            out.append(Geometry("box", origin, tuple(size[:3]), name))
        elif kind == int(gt.mjGEOM_SPHERE):
            out.append(Geometry("sphere", origin, (size[0],), name))
        elif kind == int(gt.mjGEOM_ELLIPSOID):
            out.append(Geometry("sphere", origin, (float(size[:3].max()),), name))
        elif kind == int(gt.mjGEOM_CAPSULE):
            out.append(Geometry("capsule", origin, (size[0], size[1]), name))
        elif kind == int(gt.mjGEOM_CYLINDER):
            out.append(Geometry("cylinder", origin, (size[0], size[1]), name))
        elif kind == int(gt.mjGEOM_MESH):
            mesh = model.geom_dataid[g]
            adr, num = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            verts = np.array(model.mesh_vert[adr:adr + num], dtype=float)
            out.append(Geometry("mesh", origin, (), name, vertices=verts))
    return out


def _movable_joint(model: mujoco.MjModel, j: int, parent: str, child: str,
                   origin: np.ndarray) -> Joint:
    jt = mujoco.mjtJoint
    kind = int(model.jnt_type[j])
    name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
    limited = bool(model.jnt_limited[j])
    lower, upper = model.jnt_range[j] if limited else (-np.inf, np.inf)
    return Joint(
        name=name,
        kind="revolute" if kind == int(jt.mjJNT_HINGE) else "prismatic",
        parent=parent, child=child, origin=origin, axis=model.jnt_axis[j].copy(),
        lower=float(lower), upper=float(upper), anchor=model.jnt_pos[j].copy(),
        ref=float(model.qpos0[model.jnt_qposadr[j]]),
    )


def _tree(model: mujoco.MjModel, path: Path) -> tuple[list[Link], list[Joint]]:
    jt = mujoco.mjtJoint
    links: list[Link] = []
    joints: list[Joint] = []
    frame_of: dict[int, str] = {}
    tops = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if len(tops) != 1:
        names = [_name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in tops]
        raise RobotDescriptionError(
            f"{path}: the world holds {len(tops)} bodies {names}; name the hand's root body"
        )
    for b in range(1, model.nbody):
        name = _name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        jnts = list(range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]))
        kinds = [int(model.jnt_type[j]) for j in jnts]
        if int(jt.mjJNT_BALL) in kinds:
            raise RobotDescriptionError(f"{path}: body {name!r}: ball joints are not supported")
        if int(jt.mjJNT_FREE) in kinds:
            if b != tops[0]:
                raise RobotDescriptionError(f"{path}: body {name!r}: free joint below the root")
            warnings.warn(f"{path}: free joint of root body {name!r} ignored", stacklevel=3)
            jnts = []
        origin = make_transform(model.body_pos[b], quat_wxyz_matrix(model.body_quat[b]))
        if b == tops[0] and not jnts:
            links.append(Link(name, _geometries(model, b)))
            frame_of[b] = name
            continue
        if b == tops[0]:
            links.append(Link("world"))
            frame_of[0] = "world"
        parent = frame_of[int(model.body_parentid[b])]
        if not jnts:
            links.append(Link(name, _geometries(model, b)))
            joints.append(Joint(f"{name}_fixed", "fixed", parent, name, origin))
        for k, j in enumerate(jnts):
            last = k == len(jnts) - 1
            jname = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
            child = name if last else f"{name}#{jname}"
            links.append(Link(child, _geometries(model, b) if last else []))
            joints.append(_movable_joint(model, j, parent, child, origin if k == 0 else np.eye(4)))
            parent = child
        frame_of[b] = name
    return links, joints


def _couplings(model: mujoco.MjModel, actuated: set[str]) -> dict[str, Mimic]:
    """Mimic couplings from joint equalities and narrow two-joint fixed tendons."""
    out: dict[str, Mimic] = {}
    jname = lambda j: _name(model, mujoco.mjtObj.mjOBJ_JOINT, j)  # noqa: E731
    for e in range(model.neq):
        if int(model.eq_type[e]) != int(mujoco.mjtEq.mjEQ_JOINT) or not model.eq_active0[e]:
            continue
        j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
        a = model.eq_data[e][:5]
        if j2 < 0 or np.any(np.abs(a[2:]) > 1e-12):
            warnings.warn(f"equality {e}: only linear two-joint couplings are read", stacklevel=3)
            continue
        q1, q2 = model.qpos0[model.jnt_qposadr[j1]], model.qpos0[model.jnt_qposadr[j2]]
        out[jname(j1)] = Mimic(jname(j2), float(a[1]), float(q1 + a[0] - a[1] * q2))
    for t in range(model.ntendon):
        adr, num = model.tendon_adr[t], model.tendon_num[t]
        if num != 2 or not model.tendon_limited[t]:
            continue
        if any(int(model.wrap_type[adr + k]) != int(mujoco.mjtWrap.mjWRAP_JOINT) for k in (0, 1)):
            continue
        (ja, ca), (jb, cb) = [(jname(model.wrap_objid[adr + k]), model.wrap_prm[adr + k])
                              for k in (0, 1)]
        if (ja in actuated) == (jb in actuated):
            continue
        (dep, cd), (src, cs) = ((ja, ca), (jb, cb)) if jb in actuated else ((jb, cb), (ja, ca))
        lo, hi = model.tendon_range[t]
        if (hi - lo) / abs(cd) > TENDON_COUPLING_BAND or dep in out:
            continue
        out[dep] = Mimic(src, float(-cs / cd), float(0.5 * (lo + hi) / cd))
    return out


def read_mjcf(path: str | Path, root_body: str | None = None) -> MjcfSource:
    """Compile an MJCF file with MuJoCo and read its hand (see module docstring)."""
    path = Path(path)
    spec = load_spec(path, root_body)
    try:
        model = spec.compile()
        xml = spec.to_xml()
    except Exception as exc:
        raise RobotDescriptionError(f"{path}: MuJoCo cannot compile it ({exc})") from exc
    links, joints = _tree(model, path)
    actuated: list[str] = []  # joints driven by actuators, in actuator order
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT):
            name = _name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[a][0])
            if name not in actuated:
                actuated.append(name)
    mimics = _couplings(model, set(actuated))
    for j in joints:
        if j.name in mimics:
            j.mimic = mimics[j.name]
    sites = {}
    for s in range(model.nsite):
        body = _name(model, mujoco.mjtObj.mjOBJ_BODY, model.site_bodyid[s])
        tf = make_transform(model.site_pos[s], quat_wxyz_matrix(model.site_quat[s]))
        sites[_name(model, mujoco.mjtObj.mjOBJ_SITE, s) or f"site{s}"] = (body, tf)
    try:
        desc = HandDescription(path.stem, links, joints)
    except RobotDescriptionError as exc:
        raise RobotDescriptionError(f"{path}: {exc}") from exc
    return MjcfSource(desc, sites, actuated, xml, path)


"""A robot hand–object scene in MuJoCo, for open-loop replay and residual RL (issue 10).

The scene is built in the pipeline's world frame (the camera frame of a track): gravity
9.81 m/s² along the sequence's gravity direction, the object a free body made of its convex
parts at its ground-truth initial pose, the hand `RobotHand.mjcf(root="mocap")`: a free base
welded to a mocap body (the wrist is driven by moving the mocap body to the trajectory's
`wrist_rot`/`wrist_transl`), position servos on the actuated joints and joint equalities for
the coupled (mimic) joints, as `robot/mjcf_write.py` generates them.

A table (`table=True`): a plane perpendicular to gravity through the object's lowest point at
the first frame, i.e. the support the object rests on before it is grasped (SynthHOI: its
world's z = 0 plane, exactly). A sequence whose object does not start resting would get a
plane it does not touch; `table=False` removes it.

Contact and solver settings (`SceneConfig`, documented in docs/sim.md):

- timestep 2 ms, implicit-fast integrator, Newton solver with 50 iterations, elliptic
  friction cones with impratio 10 (MuJoCo's advice for grasping: stiffer friction than
  normal forces, less creep of a held object);
- object–hand contacts use the object's parameters (geom priority 1): condim 4 (sliding
  and torsional friction), sliding friction 3.0, torsional 0.01 m (`sim.sd`'s); the table: condim 3,
  friction 0.5;
- the object's mass: its published YCB mass where it is a YCB object (`mass_source: ycb`,
  `sim/ycb.py`), otherwise a uniform density (500 kg/m³ default) over its parts; inertia from
  that mass spread uniformly over the parts;
- finger servos kp 10 N·m/rad (Inspire, generated MJCF), joint damping 0.1, the wrist weld's
  solref time constant 0.01 s (mjcf_write's);
- hand self-collision as the hand's MJCF declares it (the generated MJCF excludes the
  pairs the description does not list);
- one collision geometry (`collision="proxies"`, the default): the hand's collision geoms are
  its proxy spheres, `RobotHand.collision_spheres`, the very geometry the retargeting's
  penetration and contact terms and Table III's D_pen^max measure, so the simulator's signed
  distances are the proxies' (`collision="description"`: the description's primitives,
  which differ from the proxies by up to the sphere valleys and a box's corners, mm).

Read-out sensors (`sensors=True`, no effect on the physics; `BatchSim` reads the frame's last
substep's from `mujoco.rollout`'s sensor output instead of stepping each copy's `MjData`):
`c2dex_hand` (contact: the hand's subtree vs the object, `CONTACT_SLOTS` contacts of "found
force"), `c2dex_tip_<f>` (contact: fingertip link of finger f vs the object, `TIP_SLOTS`
contacts), `c2dex_kp_<f>` (framepos of the fingertip keypoint site), f = thumb … little where
the hand has that site.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import trimesh

GRAVITY = 9.81  # m/s²
FINGERS = ("thumb", "index", "middle", "ring", "little")
CONTACT_SLOTS = 32  # hand–object contacts a `c2dex_hand` sensor reports (more: BatchSim re-steps)
TIP_SLOTS = 16      # per fingertip link


@dataclass(frozen=True)
class SceneConfig:
    """Physics of a replay / RL scene (see module docstring)."""

    timestep: float = 0.002
    iterations: int = 50
    impratio: float = 10.0
    density: float = 500.0          # kg/m³ (an object with no published mass; the grip's estimate)
    mass_source: str = "ycb"        # ycb: the published mass of a YCB object (sim/ycb.py) | density
    friction: float = 3.0           # object–hand sliding friction (= sim.sd's: docs/sim.md)
    torsional: float = 0.01         # m (= sim.sd's)
    rolling: float = 0.0001         # m
    table: bool = True
    table_friction: float = 0.5
    kp: float = 10.0                # finger position servos (generated MJCF only), N·m/rad
    damping: float = 0.1            # finger joint damping (generated MJCF only)
    max_speed: float = 50.0         # m/s or rad/s: a body faster than this is a diverged simulation
    collision: str = "proxies"      # hand collision geoms: proxies (its spheres) | description
    wrist_path: str = "track"       # mocap target between frames: track | interpolate | hold (sim/batch.py)
    weld_timeconst: float = 0.01    # s: the wrist weld's solref time constant (damping ratio 1)

    def __post_init__(self) -> None:
        if self.collision not in ("proxies", "description"):
            raise ValueError("sim.scene.collision must be 'proxies' or 'description', "
                             f"got {self.collision!r}")
        if not 2 * self.timestep <= self.weld_timeconst:   # MuJoCo resolves no faster time constant
            raise ValueError(f"sim.scene.weld_timeconst {self.weld_timeconst} s must be at least twice the "
                             f"timestep ({2 * self.timestep} s)")
        if self.mass_source not in ("ycb", "density"):
            raise ValueError(f"sim.scene.mass_source must be 'ycb' or 'density', got {self.mass_source!r}")
        if self.wrist_path not in ("track", "interpolate", "hold"):
            raise ValueError("sim.scene.wrist_path must be 'track', 'interpolate' or 'hold', "
                             f"got {self.wrist_path!r}")


def _floats(a) -> str:
    return " ".join(f"{x:.9g}" for x in np.asarray(a, np.float64).reshape(-1))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """A rotation matrix (3, 3) as MuJoCo's unit quaternion (w, x, y, z)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, np.float64).reshape(9))
    return q


def table_plane(parts: list[trimesh.Trimesh], pose0: np.ndarray, gravity_dir: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal) of the support plane under the object at its first pose."""
    g = np.asarray(gravity_dir, np.float64)
    g = g / np.linalg.norm(g)
    verts = np.concatenate([p.vertices for p in parts]) @ pose0[:3, :3].T + pose0[:3, 3]
    low = verts[np.argmax(verts @ g)]
    return low, -g


def _plane_quat(normal: np.ndarray) -> np.ndarray:
    """Quaternion turning +z onto `normal`."""
    z = np.array([0.0, 0.0, 1.0])
    n = normal / np.linalg.norm(normal)
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1, 0, 0])
    angle = np.arctan2(s, c)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / s])


def hand_mjcf(hand, cfg: SceneConfig) -> str:
    """The hand's MJCF with a mocap-welded base (servo gains from `cfg` where generated)."""
    if hand.spec.mjcf_xml is None:
        return hand.mjcf(root="mocap", kp=cfg.kp, damping=cfg.damping, timestep=cfg.timestep)
    return hand.mjcf(root="mocap")


def _proxy_geoms(root: ET.Element, hand) -> None:
    """Replace the hand's collision geoms by its proxy spheres (link frames = body frames)."""
    bodies = {b.get("name"): b for b in root.iter("body")}
    for body in bodies.values():
        for geom in body.findall("geom"):
            if geom.get("class") == "collision" or geom.get("contype", "1") != "0":
                body.remove(geom)
    spheres = hand._sphere_set
    for k, (li, centre, radius) in enumerate(zip(spheres.link_index, spheres.centres, spheres.radii,
                                                  strict=True)):
        link = hand.link_names[int(li)]
        if link not in bodies:
            raise ValueError(f"scene: the hand's MJCF has no body '{link}' for its collision sphere {k}")
        ET.SubElement(bodies[link], "geom", {"name": f"proxy{k}", "type": "sphere", "class": "collision",
                                             "size": f"{float(radius):.9g}", "pos": _floats(centre)})


def _collides(body: ET.Element) -> bool:
    return any(g.get("class") == "collision" or g.get("contype", "1") != "0" for g in body.findall("geom"))


def _add_sensors(root: ET.Element, hand_root: str) -> None:
    """The read-out sensors (see module) for the hand whose base body is `hand_root`. A
    fingertip's contact sensor watches the body that carries its keypoint site, or, where that
    body has no collision geometry (a URDF's fixed tip frame), its nearest ancestor that has."""
    parent = {child: body for body in root.iter("body") for child in body.findall("body")}
    tip_body: dict[str, str] = {}
    for body in root.iter("body"):
        for site in body.findall("site"):
            for f in FINGERS:
                if site.get("name") == f"kp_{f}_tip" and body.get("name"):
                    carrier = body
                    while not _collides(carrier) and carrier in parent:
                        carrier = parent[carrier]
                    tip_body[f] = carrier.get("name")
    sensor = root.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "contact", name="c2dex_hand", subtree1=hand_root, body2="object",
                  data="found force", reduce="none", num=str(CONTACT_SLOTS))
    for f, body in tip_body.items():
        ET.SubElement(sensor, "contact", name=f"c2dex_tip_{f}", body1=body, body2="object",
                      data="found force", reduce="none", num=str(TIP_SLOTS))
        ET.SubElement(sensor, "framepos", name=f"c2dex_kp_{f}", objtype="site", objname=f"kp_{f}_tip")


def scene_xml(hand, parts: list[trimesh.Trimesh], pose0: np.ndarray, gravity_dir: np.ndarray,
              cfg: SceneConfig, sensors: bool = True, object_name: str | None = None) -> str:
    """MJCF text of the scene: `hand` (a RobotHand), object `parts` in the object frame at
    `pose0` (4, 4) object → world, `gravity_dir` (3,) in that world; `sensors`: the read-out
    sensors (see module); `object_name`: its YCB id, for its published mass."""
    g = check_scene_inputs(parts, pose0, gravity_dir)
    root = ET.fromstring(hand_mjcf(hand, cfg))
    for weld in root.iter("weld"):
        if weld.get("body1", "").endswith("_mocap"):
            weld.set("solref", f"{cfg.weld_timeconst:.9g} 1")
    if cfg.collision == "proxies":
        _proxy_geoms(root, hand)
    add_world(root, parts, pose0, g, cfg, object_name)
    if sensors:
        _add_sensors(root, hand.description.root)
    return ET.tostring(root, encoding="unicode")


def check_scene_inputs(parts: list[trimesh.Trimesh], pose0: np.ndarray, gravity_dir: np.ndarray
                       ) -> np.ndarray:
    """The gravity direction (3,) as floats, after checking the object's parts and pose."""
    if not parts:
        raise ValueError("scene: the object has no convex parts")
    if not np.isfinite(pose0).all():
        raise ValueError("scene: the object's initial pose contains NaN or inf")
    g = np.asarray(gravity_dir, np.float64)
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) < 1e-9:
        raise ValueError(f"scene: gravity direction {g.tolist()} is not a finite non-zero 3-vector")
    return g


def add_world(root: ET.Element, parts: list[trimesh.Trimesh], pose0: np.ndarray, g: np.ndarray,
              cfg: SceneConfig, object_name: str | None) -> None:
    """Everything of the scene but the hand, into the MJCF `root`: the physics options (replacing
    any), the free object and the table. Shared by the robot's scene and the human hand's
    (`sim/human.py`), so both run the same physics."""
    for old in root.findall("option"):
        root.remove(old)
    gravity = _floats(GRAVITY * g / np.linalg.norm(g))
    option = ET.Element("option", timestep=f"{cfg.timestep:.9g}", gravity=gravity,
                        cone="elliptic", impratio=f"{cfg.impratio:.9g}", solver="Newton",
                        iterations=str(cfg.iterations), integrator="implicitfast")
    root.insert(1, option)
    asset = root.find("asset")
    if asset is None:
        asset = ET.Element("asset")
        root.insert(2, asset)
    world = root.find("worldbody")
    if world is None:
        world = ET.SubElement(root, "worldbody")
    friction = f"{cfg.friction:.9g} {cfg.torsional:.9g} {cfg.rolling:.9g}"
    body = ET.SubElement(world, "body", name="object", pos=_floats(pose0[:3, 3]),
                         quat=_floats(quat_wxyz(pose0[:3, :3])))
    ET.SubElement(body, "freejoint", name="object_free")
    density = object_density(parts, object_name, cfg)
    for k, part in enumerate(parts):
        ET.SubElement(asset, "mesh", name=f"object_part{k}", vertex=_floats(part.vertices))
        ET.SubElement(body, "geom", name=f"object_part{k}", type="mesh", mesh=f"object_part{k}",
                      density=f"{density:.9g}", friction=friction, condim="4", priority="1",
                      contype="1", conaffinity="1", rgba="0.9 0.6 0.2 1")
    if cfg.table:
        point, normal = table_plane(parts, pose0, g)
        ET.SubElement(world, "geom", name="table", type="plane", size="0 0 0.01", pos=_floats(point),
                      quat=_floats(_plane_quat(normal)), friction=f"{cfg.table_friction:.9g} 0.005 0.0001",
                      condim="3", priority="1", contype="1", conaffinity="1", rgba="0.5 0.5 0.5 1")


@dataclass
class SceneIndex:
    """Addresses in a compiled scene model."""

    ctrl_joints: list[str]          # actuated joints in actuator order
    base_qpos: int                  # the hand base free joint's qpos address (7 values)
    base_dof: int
    object_qpos: int
    object_dof: int
    object_body: int
    base_body: int
    object_geoms: np.ndarray        # geom ids of the object
    hand_geoms: np.ndarray          # geom ids of the hand
    tip_sites: np.ndarray           # site ids of the 5 fingertip keypoints (−1 where absent)
    tip_bodies: np.ndarray          # body carrying each fingertip's collision geometry (−1: absent)
    mass: float                     # the object's mass, kg

    @classmethod
    def of(cls, model, hand) -> SceneIndex:
        import mujoco

        root = hand.description.root
        base_j = model.joint(f"{root}_free")
        obj_j = model.joint("object_free")
        obj_body = model.body("object").id
        ctrl = []
        for i in range(model.nu):
            jid = model.actuator_trnid[i, 0]
            ctrl.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jid))
        missing = sorted(set(hand.joint_names) - set(ctrl))
        if missing:
            raise ValueError(f"scene: actuated joints {missing} have no actuator in the hand's MJCF")
        geom_body = model.geom_bodyid
        hand_bodies = {i for i in range(model.nbody) if i != obj_body and i != 0
                       and model.body_mocapid[i] < 0}
        hand_geoms = np.array([g for g in range(model.ngeom) if geom_body[g] in hand_bodies], int)
        colliding = {int(geom_body[g]) for g in hand_geoms
                     if model.geom_contype[g] or model.geom_conaffinity[g]}
        tips, tip_bodies = [], []
        for f in FINGERS:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"kp_{f}_tip")
            tips.append(sid)
            b = int(model.site_bodyid[sid]) if sid >= 0 else -1
            while b > 0 and b not in colliding:   # a fixed tip frame: the link that carries it
                b = int(model.body_parentid[b])
            tip_bodies.append(b if b > 0 else -1)
        return cls(ctrl, int(base_j.qposadr[0]), int(base_j.dofadr[0]), int(obj_j.qposadr[0]),
                   int(obj_j.dofadr[0]), obj_body, int(model.body(root).id),
                   np.flatnonzero(geom_body == obj_body), hand_geoms,
                   np.array(tips, int), np.array(tip_bodies, int), float(model.body_subtreemass[obj_body]))


def object_density(parts: list[trimesh.Trimesh], name: str | None, cfg: SceneConfig) -> float:
    """kg/m³ of the object's parts: its published mass (`sim/ycb.py`) spread over their volume, or
    `cfg.density`."""
    from .ycb import object_mass

    volume = float(sum(abs(p.volume) for p in parts))
    return object_mass(name, volume, cfg.density, cfg.mass_source) / volume


def build_scene(hand, parts: list[trimesh.Trimesh], pose0: np.ndarray, gravity_dir: np.ndarray,
                cfg: SceneConfig | None = None, sensors: bool = True, object_name: str | None = None):
    """(MjModel, SceneIndex) of the scene (see `scene_xml`); `object_name` (a YCB id) gives the
    object its published mass."""
    import mujoco

    cfg = cfg or SceneConfig()
    model = mujoco.MjModel.from_xml_string(scene_xml(hand, parts, pose0, gravity_dir, cfg, sensors,
                                                     object_name))
    return model, SceneIndex.of(model, hand)

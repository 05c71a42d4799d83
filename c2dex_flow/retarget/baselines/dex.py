"""Baselines through the third-party `dex-retargeting` package (0.5.0): its vector optimiser
(AnyTeleop) and its DexPilot optimiser, frame by frame with its own warm start (NLopt SLSQP).

dex-retargeting solves joints only; the wrist pose is the same hand frame fitted to the human
keypoints that starts `retarget_init` (`reference_wrist`). Human keypoints enter as vectors in
the robot's root frame, scaled by the robot/human palm-length ratio (`scaling=None`). The
robot is given to it as a kinematics-only URDF written from our description, with one fixed
link per mapped keypoint (`kp_<name>`), so keypoint offsets and MJCF-sourced hands work too.
"""

from __future__ import annotations

import logging
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from c2dex_flow.io.robot_traj import RobotTrajectory
from c2dex_flow.robot import RobotHand, write_urdf
from c2dex_flow.robot.description import HandDescription, Joint, Link
from c2dex_flow.robot.keypoints import FINGERS, KEYPOINT_NAMES, TIP_INDICES
from c2dex_flow.robot.kinematics import base_from_root

from ..frames import MIDDLE1, WRIST
from ..init import reference_wrist

log = logging.getLogger(__name__)
METHODS = ("vector", "dexpilot")


@dataclass(frozen=True)
class DexRetargetConfig:
    """Options passed to dex-retargeting (its defaults unless said)."""

    scaling: float | None = None        # None: robot / human palm length (wrist → middle MCP)
    huber_delta: float | None = None    # None: the package's per-method default
    low_pass_alpha: float | None = None  # None: no output filter (offline input is smooth)


def kinematic_urdf(hand: RobotHand, directory: Path) -> Path:
    """Write a collision-free URDF of `hand` with a fixed `kp_<name>` link per mapped keypoint."""
    desc = hand.description
    links = [Link(ln.name, [], ln.inertial) for ln in desc.links]
    joints = list(desc.joints)
    for name, point in zip(KEYPOINT_NAMES, hand.spec.keypoints, strict=True):
        if point is None:
            continue
        links.append(Link(f"kp_{name}"))
        origin = np.eye(4)
        origin[:3, 3] = point.offset
        joints.append(Joint(f"kp_{name}_joint", "fixed", point.link, f"kp_{name}", origin))
    path = Path(directory) / f"{desc.name}_kinematic.urdf"
    path.write_text(write_urdf(HandDescription(desc.name, links, joints)))
    return path


def palm_scaling(hand: RobotHand, human_keypoints: np.ndarray) -> float:
    """Robot palm length (rest pose) over the human's median palm length."""
    with torch.no_grad():
        kp = hand.keypoints(hand.rest_pose()).positions.double().numpy()
    robot = np.linalg.norm(kp[MIDDLE1] - kp[WRIST])
    human = np.median(np.linalg.norm(human_keypoints[:, MIDDLE1] - human_keypoints[:, WRIST], axis=-1))
    return float(robot / human)


def _build_inside(config, directory: Path):
    """`config.build()` with the package's own temporary copy of the URDF made inside
    `directory`: `build` writes it to a fresh `mkdtemp` and never removes it (one leaked
    folder per call in the system temp dir). Only the main thread of a worker calls this."""
    saved = tempfile.tempdir
    tempfile.tempdir = str(directory)
    try:
        return config.build()
    finally:
        tempfile.tempdir = saved


def _config(hand: RobotHand, method: str, urdf: Path, cfg: DexRetargetConfig, scaling: float):
    from dex_retargeting.retargeting_config import RetargetingConfig

    tips = [f"kp_{KEYPOINT_NAMES[i]}" for f, i in zip(FINGERS, TIP_INDICES, strict=True)
            if f in hand.fingers]
    common = dict(urdf_path=str(urdf), wrist_link_name="kp_wrist", scaling_factor=scaling,
                  target_joint_names=list(hand.joint_names),
                  low_pass_alpha=-1.0 if cfg.low_pass_alpha is None else cfg.low_pass_alpha)
    if cfg.huber_delta is not None:
        common["huber_delta"] = cfg.huber_delta
    if method == "vector":
        human_tips = [i for f, i in zip(FINGERS, TIP_INDICES, strict=True) if f in hand.fingers]
        return RetargetingConfig(type="vector", target_origin_link_names=["kp_wrist"] * len(tips),
                                 target_task_link_names=tips,
                                 target_link_human_indices=np.array([[0] * len(tips), human_tips]),
                                 **common)
    return RetargetingConfig(type="DexPilot", finger_tip_link_names=tips, **common)


def dex_retarget(hand: RobotHand, human_keypoints: np.ndarray, method: str = "vector",
                 config: DexRetargetConfig | None = None, fps: float = 30.0) -> RobotTrajectory:
    """Retarget (T, 21, 3) world keypoints with dex-retargeting's `method` ("vector" or
    "dexpilot"). Its per-frame solve time is in `info["ms_per_frame"]`."""
    if method not in METHODS:
        raise ValueError(f"dex-retargeting method must be one of {METHODS}, got {method!r}")
    if not bool(hand.keypoint_mask[WRIST]):
        raise ValueError(f"{hand.name}: dex-retargeting needs a wrist keypoint in the hand map")
    cfg = config or DexRetargetConfig()
    kp = np.asarray(human_keypoints, np.float64)
    rot, transl = reference_wrist(hand, kp)
    scaling = cfg.scaling if cfg.scaling is not None else palm_scaling(hand, kp)
    # human keypoints in the base frame (wrist at the origin), then in the URDF root frame
    local = np.einsum("tki,tij->tkj", kp - kp[:, WRIST:WRIST + 1], rot)
    b = base_from_root(hand.description, hand.spec.base_link, hand.spec.link_from_base)
    root = local @ b[:3, :3]
    with tempfile.TemporaryDirectory() as tmp:
        config = _config(hand, method, kinematic_urdf(hand, Path(tmp)), cfg, scaling)
        retargeting = _build_inside(config, Path(tmp))
    indices = retargeting.optimizer.target_link_human_indices
    refs = root[:, indices[1]] - root[:, indices[0]]
    dof = retargeting.optimizer.robot.dof_joint_names
    pick = [dof.index(n) for n in hand.joint_names]
    out = np.zeros((len(kp), len(pick)))
    start = time.perf_counter()
    for t in range(len(kp)):  # the package solves one frame at a time, warm-started
        out[t] = retargeting.retarget(refs[t])[pick]
    elapsed = time.perf_counter() - start
    lim = hand.limits.double().numpy()
    q = np.clip(out, lim[:, 0], lim[:, 1])  # SLSQP may end a hair outside its box
    with torch.no_grad():
        full = hand.expand(torch.as_tensor(q, dtype=hand.limits.dtype)).double().numpy()
    name = "anyteleop" if method == "vector" else "dexpilot"
    traj = RobotTrajectory(hand=hand.ref, side=hand.side, full_joint_names=hand.full_joint_names,
                           actuated=hand.joint_names, q_full=full, wrist_rot=rot,
                           wrist_transl=transl,
                           contact_active=np.zeros((len(kp), 5), bool), fps=fps, method=name)
    traj.info = {"ms_per_frame": 1e3 * elapsed / max(len(kp), 1), "scaling": scaling}
    return traj


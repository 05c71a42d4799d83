"""`retarget_init`: keypoint retargeting of a human keypoint trajectory to a robot hand.

All frames are solved in one batch with the robot's differentiable FK (no per-frame loop):
wrist pose and joints minimise the weighted squared distance between corresponding robot and
human keypoints, plus a temporal smoothness term. Joints are parameterised inside their
limits. Temporal warm start: a pass on every `stride`-th frame, linearly interpolated, starts
the pass on all frames.
"""

from __future__ import annotations

import logging

import numpy as np
import torch

from c2dex_flow.hand.rotation import axis_angle_to_matrix
from c2dex_flow.io.robot_traj import RobotTrajectory
from c2dex_flow.robot import RobotHand
from c2dex_flow.robot.keypoints import TIP_INDICES

from .config import InitConfig
from .frames import WRIST, human_hand_frame, to_world
from .fused import temporal_smoothness
from .lm import levenberg_marquardt
from .params import MotionParams, interpolate_frames

log = logging.getLogger(__name__)


def keypoint_weights(hand: RobotHand, tip_weight: float) -> torch.Tensor:
    """(21,) weights: 0 where the robot has no keypoint, `tip_weight` at tips, 1 elsewhere."""
    w = hand.keypoint_mask.double()
    w[list(TIP_INDICES)] *= tip_weight
    return w


def reference_wrist(hand: RobotHand, human_kp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rot (T, 3, 3), transl (T, 3)) of the base frame fitted to the human keypoints, placing
    the robot's rest wrist keypoint on the human wrist."""
    rot = human_hand_frame(human_kp, hand.side)
    with torch.no_grad():
        wrist = hand.keypoints(hand.rest_pose().double()).positions[WRIST].double().numpy()
    if not bool(hand.keypoint_mask[WRIST]):
        wrist = np.zeros(3)
    return rot, human_kp[:, WRIST] - rot @ wrist


def smoothness(q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor,
               transl_scale: float) -> torch.Tensor:
    """Σ_t ‖Δq‖² + ‖ΔR‖²_F + ‖Δt / transl_scale‖² over consecutive frames."""
    if len(q) < 2:
        return q.sum() * 0.0
    return temporal_smoothness(q, rot, transl, transl_scale)  # one node, hand-written backward


def _fit(hand: RobotHand, params: MotionParams, target: torch.Tensor, weights: torch.Tensor,
         cfg: InitConfig, iterations: int) -> None:
    opt = torch.optim.Adam(params.parameters(), lr=cfg.lr)
    T = target.shape[0]
    for _ in range(iterations):
        opt.zero_grad(set_to_none=True)
        q, rot, transl = params()
        pts = to_world(hand.keypoints(q).positions, rot, transl)
        fit = ((pts - target).square().sum(-1) * weights).sum() / T
        loss = fit + cfg.smooth * smoothness(q, rot, transl, cfg.transl_scale) / T
        loss.backward()
        opt.step()


def _fit_lm(hand: RobotHand, params: MotionParams, target: torch.Tensor, weights: torch.Tensor,
            cfg: InitConfig, iterations: int) -> None:
    """Frame-independent Levenberg–Marquardt on the weighted keypoint residuals (float64),
    with a weak pull (`cfg.prior`) toward the start against unobservable joints."""
    f64 = torch.float64
    n = params.u.shape[1]
    x0 = torch.cat([params.u, params.omega, params.delta], 1).detach().to(f64)
    sw = weights.to(f64).sqrt()[None, :, None]
    lo, span, finite = params.lo.to(f64), params.span.to(f64), params.finite
    rot_ref, t_ref = params.rot_ref.to(f64), params.transl_ref.to(f64)
    tgt, prior = target.to(f64), cfg.prior ** 0.5

    def residual(x: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        u, omega, delta = x[:, :n], x[:, n:n + 3], x[:, n + 3:]
        q = torch.where(finite, lo + span * torch.sigmoid(u), u)
        rot = rot_ref.index_select(0, rows) @ axis_angle_to_matrix(omega)
        transl = t_ref.index_select(0, rows) + params.transl_scale * delta
        pts = to_world(hand.keypoints(q).positions, rot, transl)
        fit = ((pts - tgt.index_select(0, rows)) * sw).flatten(1)
        return torch.cat([fit, prior * (x - x0.index_select(0, rows))], 1)

    x = levenberg_marquardt(residual, x0, iterations)
    with torch.no_grad():
        dt = params.u.dtype
        params.u.copy_(x[:, :n].to(dt))
        params.omega.copy_(x[:, n:n + 3].to(dt))
        params.delta.copy_(x[:, n + 3:].to(dt))


def retarget_init(hand: RobotHand, human_keypoints: np.ndarray, config: InitConfig | None = None,
                  fps: float = 30.0) -> RobotTrajectory:
    """Robot trajectory (wrist pose + joints) whose keypoints follow `human_keypoints`
    (T, 21, 3, world frame, `c2dex_flow.hand.KEYPOINT_NAMES` order). Human keypoints the robot
    lacks (a four-finger hand's little finger) are ignored."""
    cfg = config or InitConfig()
    kp = np.asarray(human_keypoints, np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (21, 3) or not np.isfinite(kp).all():
        raise ValueError(f"human_keypoints must be finite (T, 21, 3), got shape {kp.shape}")
    T = len(kp)
    dt = hand.limits.dtype
    rot_ref, transl_ref = reference_wrist(hand, kp)
    weights = keypoint_weights(hand, cfg.tip_weight).to(dt)
    # start mid-range: at a limit the sigmoid is flat and the first steps go nowhere
    lo, hi = hand.limits[:, 0], hand.limits[:, 1]
    q_rest = torch.where(torch.isfinite(lo) & torch.isfinite(hi), 0.5 * (lo + hi), hand.rest_pose())

    def params_for(frames: np.ndarray, u=None, omega=None, delta=None) -> MotionParams:
        p = MotionParams(hand.limits, q_rest.expand(len(frames), -1),
                         torch.as_tensor(rot_ref[frames], dtype=dt),
                         torch.as_tensor(transl_ref[frames], dtype=dt), cfg.transl_scale)
        with torch.no_grad():
            for name, value in (("u", u), ("omega", omega), ("delta", delta)):
                if value is not None:
                    getattr(p, name).copy_(torch.as_tensor(value, dtype=dt))
        return p

    if cfg.solver not in ("lm", "adam"):
        raise ValueError(f"InitConfig.solver must be 'lm' or 'adam', got {cfg.solver!r}")
    fit = _fit_lm if cfg.solver == "lm" else _fit
    warm = {}
    if cfg.stride > 1 and T > 2 * cfg.stride and cfg.coarse_iterations > 0:
        keys = np.unique(np.append(np.arange(0, T, cfg.stride), T - 1))
        coarse = params_for(keys)
        fit(hand, coarse, torch.as_tensor(kp[keys], dtype=dt), weights, cfg, cfg.coarse_iterations)
        warm = {name: interpolate_frames(getattr(coarse, name).detach().double().numpy(), keys, T)
                for name in ("u", "omega", "delta")}
    params = params_for(np.arange(T), **warm)
    fit(hand, params, torch.as_tensor(kp, dtype=dt), weights, cfg, cfg.iterations)
    if cfg.solver == "lm" and cfg.smooth_iterations > 0:  # the frames' coupling, by Adam
        _fit(hand, params, torch.as_tensor(kp, dtype=dt), weights, cfg, cfg.smooth_iterations)
    return motion_trajectory(hand, params, np.zeros((T, 5), bool), fps, "keypoint_init")


def motion_trajectory(hand: RobotHand, params: MotionParams, active: np.ndarray, fps: float,
                      method: str) -> RobotTrajectory:
    """The `RobotTrajectory` of optimised parameters."""
    with torch.no_grad():
        q, rot, transl = params()
        full = hand.expand(q)
    return RobotTrajectory(hand=hand.ref, side=hand.side, full_joint_names=hand.full_joint_names,
                           actuated=hand.joint_names, q_full=full.double().numpy(),
                           wrist_rot=rot.double().numpy(), wrist_transl=transl.double().numpy(),
                           contact_active=np.asarray(active, bool), fps=fps, method=method)

"""A serial kinematic chain read from a compiled MuJoCo model: batched FK and Jacobians in numpy.

The chain runs from the model's root body (the robot base) to one tip body through hinge
joints, with MuJoCo's own conventions: a body's frame is its parent's composed with
(`body_pos`, `body_quat`); each hinge rotates by q − qpos0 about `jnt_axis` through
`jnt_pos`, both in the body frame. Numpy instead of `mj_kinematics` so that the IK and the
placement search solve many configurations at once; tests compare it with MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=np.float64))
    return out.reshape(3, 3)


def _skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) → (..., 3, 3) cross-product matrices."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


@dataclass(frozen=True)
class ChainPoses:
    """FK of a batch: `tip` (B, 4, 4); per variable joint its world axis `axes` (B, n, 3) and
    a point on it `anchors` (B, n, 3). Frame: the chain's root."""

    tip: np.ndarray
    axes: np.ndarray
    anchors: np.ndarray


def _align(axis: np.ndarray, anchor: np.ndarray) -> np.ndarray:
    """4×4 frame at `anchor` whose z is the unit `axis`."""
    z = axis / np.linalg.norm(axis)
    x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    out[:3, 3] = anchor
    return out


def _hinge(axis: np.ndarray, anchor: np.ndarray, angle: float) -> np.ndarray:
    """4×4 rotation by `angle` about `axis` through `anchor` (body frame)."""
    k = _skew(axis / np.linalg.norm(axis))
    rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = anchor - rot @ anchor
    return out


class KinematicChain:
    """Root → `tip_body` of `model`; the hinges named in `joints` are the variables (their
    order is the order of q), any other hinge on the path is held at `fixed[name]` (default 0).

    `body_ids` lists the chain bodies root first; `joint_body` (n,) the chain index of each
    variable's body, so a point on chain body k moves with the variables whose `joint_body` ≤ k.
    Internally the chain is G₀ Rz(q₁ − q0₁) G₁ … Rz(qₙ − q0ₙ) Gₙ: each hinge expressed in a
    frame whose z is its axis, the constant transforms between them multiplied out once.
    """

    def __init__(self, model: mujoco.MjModel, tip_body: str, joints: list[str],
                 fixed: dict[str, float] | None = None) -> None:
        fixed = fixed or {}
        tip = model.body(tip_body).id
        path = []
        b = tip
        while b != 0:
            path.append(b)
            b = int(model.body_parentid[b])
        path.reverse()
        self.body_ids = path
        self.joint_names = list(joints)
        var = {name: i for i, name in enumerate(joints)}
        joint_body = np.full(len(joints), -1)
        # walk the path: accumulate constants into `acc`, cut at every variable hinge
        segments, order, q0s = [], [], []
        acc = np.eye(4)
        for k, body in enumerate(path):
            local = np.eye(4)
            local[:3, :3] = _quat_matrix(model.body_quat[body])
            local[:3, 3] = model.body_pos[body]
            acc = acc @ local
            for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
                name = model.joint(j).name
                if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                    raise ValueError(f"chain {tip_body}: joint {name!r} is not a hinge")
                q0 = float(model.qpos0[model.jnt_qposadr[j]])
                axis, anchor = model.jnt_axis[j].copy(), model.jnt_pos[j].copy()
                if name not in var:
                    acc = acc @ _hinge(axis, anchor, float(fixed.get(name, 0.0)) - q0)
                    continue
                align = _align(axis, anchor)
                segments.append(acc @ align)
                acc = np.linalg.inv(align)
                order.append(var[name])
                q0s.append(q0)
                joint_body[var[name]] = k
        segments.append(acc)
        missing = [joints[i] for i in np.flatnonzero(joint_body < 0)]
        if missing:
            raise ValueError(f"chain {tip_body}: joints {missing} are not on the path from the root")
        self._segments = np.array(segments)
        self._order = np.array(order)
        self._q0 = np.array(q0s)
        self.joint_body = joint_body
        self.n = len(joints)

    def poses(self, q: np.ndarray) -> ChainPoses:
        """FK of (B, n) or (n,) joint vectors (rad); outputs have a batch axis B."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        batch = q.shape[0]
        angles = q[:, self._order] - self._q0
        cos, sin = np.cos(angles), np.sin(angles)
        axes = np.empty((batch, self.n, 3))
        anchors = np.empty((batch, self.n, 3))
        tf = np.broadcast_to(self._segments[0], (batch, 4, 4)).copy()
        for i, idx in enumerate(self._order):
            axes[:, idx] = tf[:, :3, 2]
            anchors[:, idx] = tf[:, :3, 3]
            c, s = cos[:, i, None], sin[:, i, None]
            col0 = tf[:, :, 0].copy()
            tf[:, :, 0] = c * col0 + s * tf[:, :, 1]  # tf · Rz(angle)
            tf[:, :, 1] = c * tf[:, :, 1] - s * col0
            tf = tf @ self._segments[i + 1]
        return ChainPoses(tip=tf, axes=axes, anchors=anchors)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """(..., n) → (..., 4, 4) tip pose in the root frame."""
        q = np.asarray(q, dtype=np.float64)
        return self.poses(q.reshape(-1, self.n)).tip.reshape(q.shape[:-1] + (4, 4))

    def jacobian(self, poses: ChainPoses, points: np.ndarray | None = None,
                 chain_index: np.ndarray | int | None = None) -> np.ndarray:
        """(B, 6, n) geometric Jacobian [linear; angular] in the root frame of `points` (B, 3)
        (default: the tip origin) fixed to chain body `chain_index` (default: the tip)."""
        p = poses.tip[:, :3, 3] if points is None else np.asarray(points, dtype=np.float64)
        k = len(self.body_ids) - 1 if chain_index is None else chain_index
        moves = (self.joint_body[None, :] <= np.reshape(k, (-1, 1))).astype(np.float64)  # (B|1, n)
        lin = np.cross(poses.axes, p[:, None, :] - poses.anchors) * moves[..., None]
        ang = poses.axes * moves[..., None]
        return np.concatenate([lin, ang], axis=2).transpose(0, 2, 1)

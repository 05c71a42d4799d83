"""MuJoCo cross-checks: generated and source MJCFs load; MuJoCo's kinematics agree with the
torch FK; Inspire's mimic equalities hold after settling; Shadow's coupling tendons hold."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from c2dex_flow.robot import KEYPOINT_NAMES, load_robot_hand

MM = 1e-3


def _model(hand, root="fixed"):
    model = mujoco.MjModel.from_xml_string(hand.mjcf(root=root))
    return model, mujoco.MjData(model)


def _random_q(hand, n, seed):
    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.limits[:, 0], hand.limits[:, 1]
    return lo + torch.rand(n, len(lo), generator=g, dtype=torch.float64) * (hi - lo)


def _set_full(model, data, names, values):
    for name, v in zip(names, values, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = v


@pytest.fixture(scope="module", params=[("inspire", "right"), ("inspire", "left")])
def inspire(request):
    return load_robot_hand(request.param[0], side=request.param[1], dtype=torch.float64)


@pytest.fixture(scope="module")
def shadow():
    return load_robot_hand("shadow", dtype=torch.float64)


def test_inspire_mjcf_structure(inspire):
    model, _ = _model(inspire)
    assert model.nu == 6 and model.njnt == 12 and model.neq == 6
    assert [model.actuator(i).name for i in range(model.nu)] == [
        f"act_{n}" for n in inspire.joint_names]
    assert model.ngeom == sum(len(ln.collisions) for ln in inspire.description.links)
    for name in KEYPOINT_NAMES:
        model.site(f"kp_{name}")
    for name in inspire.pad_names:
        model.site(f"pad_{name}")


@pytest.mark.parametrize("root", ["free", "mocap"])
def test_inspire_floating_roots_load(root):
    hand = load_robot_hand("inspire")
    model, data = _model(hand, root)
    assert model.nq == 12 + 7 and model.nmocap == (root == "mocap")
    mujoco.mj_step(model, data)
    if root == "mocap":  # the weld holds the hand at the mocap body
        data.mocap_pos[0] = [0.0, 0.0, 0.05]
        for _ in range(300):
            mujoco.mj_step(model, data)
        assert abs(data.body("base").xpos[2] - 0.05) < 2e-3


def test_inspire_mujoco_kinematics_agree(inspire):
    model, data = _model(inspire)
    q = _random_q(inspire, 12, seed=1)
    full = inspire.expand(q).numpy()
    kp = inspire.keypoints(q).positions.numpy()
    poses = inspire.fk(q).numpy()
    pads = inspire.pads(q)
    for b in range(len(q)):
        _set_full(model, data, inspire.full_joint_names, full[b])
        mujoco.mj_kinematics(model, data)
        for k, name in enumerate(KEYPOINT_NAMES):
            assert np.abs(data.site(f"kp_{name}").xpos - kp[b, k]).max() < MM, name
        for k, name in enumerate(inspire.pad_names):
            assert np.abs(data.site(f"pad_{name}").xpos - pads.positions[b, k].numpy()).max() < MM
        for k, link in enumerate(inspire.link_names):
            assert np.abs(data.body(link).xpos - poses[b, k, :3, 3]).max() < MM, link
            assert np.abs(data.body(link).xmat.reshape(3, 3) - poses[b, k, :3, :3]).max() < 1e-6


def test_inspire_equalities_hold_after_settling(inspire):
    model, data = _model(inspire)
    targets = torch.cat([_random_q(inspire, 3, seed=2), inspire.limits.T.double()])
    free = 0
    for target in targets:
        mujoco.mj_resetData(model, data)
        data.ctrl[:] = target.numpy()
        for _ in range(1500):  # 3 s
            mujoco.mj_step(model, data)
        got = np.array([data.qpos[model.joint(n).qposadr[0]] for n in inspire.full_joint_names])
        act = torch.tensor([got[inspire.full_joint_names.index(n)] for n in inspire.joint_names])
        expected = inspire.expand(act).numpy()
        assert np.abs(got - expected).max() < 2e-3  # rad: mimic joints follow their sources
        if data.ncon == 0:  # free motion: the position actuators reach their targets
            free += 1
            assert np.abs(act.numpy() - target.numpy()).max() < 0.01
    assert free >= 2


def test_shadow_model_and_couplings(shadow):
    model, _ = _model(shadow)
    assert model.nu == 20 and model.njnt == 24 and len(shadow.joint_names) == 20
    assert [model.joint(model.actuator(i).trnid[0]).name for i in range(model.nu)] == \
        shadow.joint_names
    lim = dict(zip(shadow.joint_names, shadow.limits.numpy(), strict=True))
    assert np.allclose(lim["robot0:WRJ1"], [-0.489, 0.14])
    assert np.allclose(lim["robot0:THJ0"], [-1.571, 0.0])
    q = _random_q(shadow, 64, seed=4)
    full = shadow.expand(q)
    col = {n: full[:, i] for i, n in enumerate(shadow.full_joint_names)}
    for f in ("FF", "MF", "RF", "LF"):
        j1, j0 = col[f"robot0:{f}J1"], col[f"robot0:{f}J0"]
        assert torch.allclose(j0, torch.clamp(0.00805 / 0.00705 * j1, 0.0, 1.571))


def _to_base(base: np.ndarray, p: np.ndarray) -> np.ndarray:
    return base[:3, :3].T @ (p - base[:3, 3])


def _base_pose(model, data, shadow):
    """World pose of Shadow's base frame (forearm body · base offset)."""
    body = data.body(shadow.spec.base_link)
    world = np.eye(4)
    world[:3, :3], world[:3, 3] = body.xmat.reshape(3, 3), body.xpos
    return world @ shadow.spec.link_from_base


def test_shadow_mujoco_kinematics_agree(shadow):
    model, data = _model(shadow)
    q = _random_q(shadow, 12, seed=5)
    full = shadow.expand(q).numpy()
    kp = shadow.keypoints(q).positions.numpy()
    poses = shadow.fk(q).numpy()
    tips = {"thumb": "th", "index": "ff", "middle": "mf", "ring": "rf", "little": "lf"}
    for b in range(len(q)):
        _set_full(model, data, shadow.full_joint_names, full[b])
        mujoco.mj_kinematics(model, data)
        base = _base_pose(model, data, shadow)
        for finger, short in tips.items():
            site = _to_base(base, data.site(f"robot0:S_{short}tip").xpos)
            assert np.abs(site - kp[b, KEYPOINT_NAMES.index(f"{finger}_tip")]).max() < MM
        for k, link in enumerate(shadow.link_names):
            if "#" in link:
                continue
            assert np.abs(_to_base(base, data.body(link).xpos) - poses[b, k, :3, 3]).max() < MM, link


def test_shadow_coupling_tendons_hold_after_settling(shadow):
    """Driving J1 in MuJoCo, the passive J0 stays inside the T_*J1c band around our J0."""
    model, data = _model(shadow)
    for target in (0.3, 0.8, 1.2):
        mujoco.mj_resetData(model, data)
        data.ctrl[:] = np.clip(0.0, model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1])
        data.ctrl[model.actuator("robot0:A_FFJ1").id] = target
        for _ in range(1500):
            mujoco.mj_step(model, data)
        j1 = data.qpos[model.joint("robot0:FFJ1").qposadr[0]]
        j0 = data.qpos[model.joint("robot0:FFJ0").qposadr[0]]
        assert abs(0.00705 * j0 - 0.00805 * j1) <= 0.001 + 1e-4
        q = shadow.rest_pose().clone()
        q[shadow.joint_names.index("robot0:FFJ1")] = float(j1)
        ours = float(shadow.expand(q)[shadow.full_joint_names.index("robot0:FFJ0")])
        assert abs(ours - j0) <= 0.001 / 0.00705 + 0.02


@pytest.mark.parametrize("root", ["free", "mocap"])
def test_shadow_floating_roots_load(shadow, root):
    model, data = _model(shadow, root)
    assert model.nq == 24 + 7 and model.nmocap == (root == "mocap")
    mujoco.mj_step(model, data)

"""One collision geometry (issue 20): the simulator's hand geoms are the retargeting's proxy
spheres, so MuJoCo's signed distances (mj_geomDistance) equal the proxies' φ − r, per link, on
random hand configurations near an object; the description's primitives do not."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.scene import SceneConfig, build_scene

BOX = (0.06, 0.05, 0.08)


@pytest.fixture(scope="module")
def hand():
    return load_robot_hand("inspire", dtype=torch.float64)


def _per_link(hand, collision: str, trials: int = 12, seed: int = 0) -> list[tuple[str, float, float]]:
    """(link, proxy distance, MuJoCo distance) per link within 2 cm of the box, each trial a
    random joint vector and the box placed near a random sphere."""
    box = trimesh.creation.box(BOX)
    obj = ObjectModel.from_trimesh(box, name="box")
    rng = np.random.default_rng(seed)
    lo, hi = hand.limits[:, 0].numpy(), hand.limits[:, 1].numpy()
    link_of = hand._sph_link.numpy()
    out = []
    for _ in range(trials):
        q = torch.as_tensor(rng.uniform(lo, hi)[None])
        spheres = hand.collision_spheres(q)
        centres, radii = spheres.centres[0].numpy(), spheres.radii.numpy()
        d = rng.normal(size=3)
        pose = np.eye(4)
        pose[:3, 3] = centres[rng.integers(len(radii))] + d / np.linalg.norm(d) * rng.uniform(0.018, 0.034)
        with torch.no_grad():
            phi = obj.sdf(torch.as_tensor(centres - pose[:3, 3], dtype=torch.float32)).double().numpy()
        model, index = build_scene(hand, [box], pose, np.array([0.0, 0.0, -1.0]),
                                   SceneConfig(table=False, collision=collision), sensors=False)
        data = mujoco.MjData(model)
        for name, v in zip(hand.full_joint_names, hand.expand(q).numpy()[0], strict=True):
            data.qpos[model.joint(name).qposadr[0]] = v
        data.qpos[index.base_qpos:index.base_qpos + 7] = [0, 0, 0, 1, 0, 0, 0]
        mujoco.mj_forward(model, data)
        fromto = np.zeros(6)
        for li, link in enumerate(hand.link_names):
            geoms = [int(g) for g in index.hand_geoms if model.geom_bodyid[g] == model.body(link).id]
            if not geoms or not (link_of == li).any():
                continue
            sim = min(mujoco.mj_geomDistance(model, data, g, int(index.object_geoms[0]), 0.05, fromto)
                      for g in geoms)
            proxy = float((phi - radii)[link_of == li].min())
            if min(sim, proxy) < 0.02:
                out.append((link, proxy, sim))
    return out


def test_proxy_and_simulator_signed_distances_agree_within_1_mm(hand):
    pairs = _per_link(hand, "proxies")
    assert len(pairs) > 30 and sum(min(p, s) < 0 for _, p, s in pairs) > 5   # touching and penetrating
    worst = max(abs(p - s) for _, p, s in pairs)
    assert worst < 0.001, worst


def test_the_description_primitives_are_a_different_geometry(hand):
    """What `collision: description` gives: the palm box's corners and the capsules' sphere
    valleys make the two disagree by millimetres somewhere (the reason for the default)."""
    pairs = _per_link(hand, "description")
    assert max(abs(p - s) for _, p, s in pairs) > 0.002


def test_the_collision_choice_is_checked():
    with pytest.raises(ValueError, match="sim.scene.collision"):
        SceneConfig(collision="meshes")

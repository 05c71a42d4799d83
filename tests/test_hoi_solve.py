"""The HOI solve: each loss term's gradient against finite differences, edge cases, and that
it does what it is for (penetration down, contact targets reached)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import trajectory_vertices
from c2dex_flow.hoi.solve import HOIObjective, HOISolveConfig, _Regulariser, solve_hoi
from c2dex_flow.io.hoi import HandTrajectory
from c2dex_flow.metrics.contact import penetration, to_object_frame


@pytest.fixture(scope="module")
def hand():
    return load_human_hand("anny")


@pytest.fixture(scope="module")
def box():
    return ObjectModel.from_trimesh(trimesh.creation.box((0.08, 0.08, 0.08)), name="box")


def _pressed_hand(T: int, depth: float = 0.008, seed: int = 0) -> HandTrajectory:
    """A flat hand whose palm is pushed `depth` into the top face of the box (z = 0.04)."""
    rng = np.random.default_rng(seed)
    pose = rng.normal(scale=0.05, size=(T, 15, 3))
    rot = np.tile(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), (T, 1, 1))  # palm (−y) → −z
    transl = np.tile([-0.03, 0.0, 0.04 - depth], (T, 1)) + rng.normal(scale=0.002, size=(T, 3))
    return HandTrajectory("right", pose, rot, transl, np.zeros(10), np.ones(T, bool), "anny")


def _box_penetration(hand, box, track: HandTrajectory, object_poses: np.ndarray) -> float:
    """The deepest penetration (m) of `track`'s hand into the box at `object_poses`."""
    verts = trajectory_vertices(hand, track)
    with torch.no_grad():
        local = torch.as_tensor(to_object_frame(verts, object_poses), dtype=torch.float32)
        return penetration(box.sdf(local).numpy())[0]


def _directional_check(fn, params, eps=1e-5):
    """Compare ∇f·d with a central difference along a random direction d, for each parameter."""
    for i, p in enumerate(params):
        for k in range(2):
            d = torch.randn_like(p, generator=torch.Generator().manual_seed(10 * i + k))
            p.grad = None
            value = fn()
            value.backward()
            analytic = float((p.grad * d).sum())
            with torch.no_grad():
                p.add_(eps * d)
                plus = float(fn())
                p.sub_(2 * eps * d)
                minus = float(fn())
                p.add_(eps * d)
            numeric = (plus - minus) / (2 * eps)
            assert abs(analytic - numeric) <= 1e-3 * max(1.0, abs(numeric)), (i, analytic, numeric)


@pytest.mark.parametrize("path", ["plain", "fused"])
@pytest.mark.parametrize("term", ["contact", "sdf", "reg"])
def test_each_loss_term_matches_finite_differences(term, path, box):
    hand64 = load_human_hand("anny", dtype=torch.float64)
    T = 3
    init = _pressed_hand(T)
    poses = np.tile(np.eye(4), (T, 1, 1))
    targets = (np.array([0, 1, 2, 2]), np.array([100, 200, 300, 400]), np.full((4, 3), 0.02))
    objective = HOIObjective(hand64, init, box, poses, targets, HOISolveConfig(), dtype=torch.float64)
    pose, d_rot, t_cm = objective.initial_variables()
    with torch.no_grad():  # move off the initial point so anchors and smoothness are not at 0
        pose.add_(0.05)
        d_rot.add_(0.02)
        t_cm.add_(0.1)
    objective.refresh(pose, d_rot, t_cm)
    evaluate = objective if path == "plain" else objective.fused
    _directional_check(lambda: evaluate(pose, d_rot, t_cm)[term], [pose, d_rot, t_cm])


def _deep_case(T: int = 6):
    """A hand pressed 1.5 cm into the box with targets on some of its vertices: every term acts."""
    init = _pressed_hand(T, depth=0.015)
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[:, :3, 3] = np.linspace(0.0, 0.01, T)[:, None]  # a moving object: the frames differ
    frames = np.repeat(np.arange(T), 3)
    vertex = np.tile([100, 200, 300], T)
    return init, poses, (frames, vertex, np.full((3 * T, 3), 0.02))


def _both_paths(objective, variables):
    """(terms, gradients of the total) of the plain path, then of the fused one, each from
    fresh gradients and a fresh near-pair selection."""
    out = []
    for evaluate in (objective, objective.fused):
        for x in variables:
            x.grad = None
        terms = evaluate(*variables, refresh=True)
        terms["total"].backward()
        out.append(({k: float(v.detach()) for k, v in terms.items()}, [x.grad.clone() for x in variables]))
    return out


def test_fused_terms_and_gradients_equal_the_plain_ones(box):
    """The solve's fused path (hand-written backward) against autograd through `__call__`."""
    hand64 = load_human_hand("anny", dtype=torch.float64)
    init, poses, targets = _deep_case()
    objective = HOIObjective(hand64, init, box, poses, targets, HOISolveConfig(), dtype=torch.float64)
    variables = objective.initial_variables()
    with torch.no_grad():
        for x, step in zip(variables, (0.05, 0.02, 0.1), strict=True):
            x.add_(step)
    (plain, g_plain), (fused, g_fused) = _both_paths(objective, variables)
    assert plain["sdf"] > 0 and plain["contact"] > 0 and plain["reg"] > 0  # each term acts
    for k in plain:
        assert fused[k] == pytest.approx(plain[k], rel=1e-12), k
    for a, b in zip(g_plain, g_fused, strict=True):
        assert torch.allclose(a, b, rtol=1e-9, atol=1e-12)


def test_fused_solve_reaches_the_plain_solve(hand, box):
    """The whole solve (float32, the pipeline's type): the fused path and `_Adam` against autograd
    and `torch.optim.Adam` end at the same loss to the printed digit and the same hand."""
    init, poses, targets = _deep_case()
    cfg = HOISolveConfig(iterations=60, log_every=10)
    plain = solve_hoi(hand, init, box, poses, targets, cfg, reference=True)
    fused = solve_hoi(hand, init, box, poses, targets, cfg)
    for k in ("total", "contact", "sdf", "reg"):
        assert f"{plain.loss_curve[k][-1]:.4g}" == f"{fused.loss_curve[k][-1]:.4g}", k
    assert plain.loss_curve["total"][-1] < 0.5 * plain.loss_curve["total"][0]
    assert np.abs(plain.hand.transl - fused.hand.transl).max() < 1e-5
    assert np.abs(plain.hand.pose - fused.hand.pose).max() < 1e-4


def test_solve_pushes_the_hand_out_and_reaches_targets(hand, box):
    T = 8
    init = _pressed_hand(T)
    poses = np.tile(np.eye(4), (T, 1, 1))
    verts0 = trajectory_vertices(hand, init)
    with torch.no_grad():
        sdf0 = box.sdf(torch.as_tensor(to_object_frame(verts0, poses), dtype=torch.float32)).numpy()
    # targets: a few palm vertices should lie on the top face
    idx = np.argsort(verts0[0, :, 2])[:5]
    frames = np.repeat(np.arange(T), len(idx))
    vertex = np.tile(idx, T)
    target = verts0[frames, vertex].copy()
    target[:, 2] = 0.04
    result = solve_hoi(hand, init, box, poses, (frames, vertex, target), HOISolveConfig(iterations=150))
    verts = trajectory_vertices(hand, result.hand)
    with torch.no_grad():
        sdf = box.sdf(torch.as_tensor(to_object_frame(verts, poses), dtype=torch.float32)).numpy()
    assert penetration(sdf)[0] < 0.5 * penetration(sdf0)[0]
    err0 = np.linalg.norm(verts0[frames, vertex] - target, axis=1).mean()
    err = np.linalg.norm(verts[frames, vertex] - target, axis=1).mean()
    assert err < 0.5 * err0
    curve = result.loss_curve
    assert curve["total"][-1] < curve["total"][0] and len(curve["iteration"]) == len(curve["total"])


def test_one_frame_and_no_contacts_are_handled(hand, box):
    init = _pressed_hand(1)
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)))
    result = solve_hoi(hand, init, box, np.eye(4)[None], empty, HOISolveConfig(iterations=30))
    assert result.hand.pose.shape == (1, 15, 3) and np.isfinite(result.hand.transl).all()
    assert all(np.isfinite(v).all() for v in result.loss_curve.values())
    assert result.loss_curve["contact"][-1] == 0.0


def test_nan_poses_are_a_clear_error(hand, box):
    init = _pressed_hand(4)
    init.pose[2, 5, 1] = np.nan
    with pytest.raises(ValueError, match=r"initial hand pose contains NaN or inf at frame 2"):
        solve_hoi(hand, init, box, np.tile(np.eye(4), (4, 1, 1)),
                  (np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3))), HOISolveConfig(iterations=5))


def test_robust_contact_bounds_the_pull_of_a_far_target(hand, box):
    """Geman–McClure: a target 20 cm from its vertex pulls far less than under the squared loss,
    a target 2 mm away about the same."""
    init = _pressed_hand(2, depth=-0.01)
    poses = np.tile(np.eye(4), (2, 1, 1))
    v0 = trajectory_vertices(hand, init)

    def pull(offset: float, scale: float) -> float:
        targets = (np.array([0]), np.array([100]), v0[0, 100][None] + [offset, 0.0, 0.0])
        cfg = HOISolveConfig(contact_scale=scale, w_sdf=0.0, w_reg=0.0)
        objective = HOIObjective(hand, init, box, poses, targets, cfg)
        pose, d_rot, t_cm = objective.initial_variables()
        objective(pose, d_rot, t_cm)["contact"].backward()
        return float(t_cm.grad.norm())

    assert pull(0.2, 2.0) < 0.02 * pull(0.2, 0.0)
    assert pull(0.002, 2.0) == pytest.approx(pull(0.002, 0.0), rel=0.02)


# -- the object's pose as a variable (`refine_object`) -------------------------------------------

REFINE = HOISolveConfig(refine_object=True)


def _moved(variables, steps=(0.05, 0.02, 0.1, 0.03, 0.2)):
    with torch.no_grad():
        for x, step in zip(variables, steps, strict=True):
            x.add_(step)


@pytest.mark.parametrize("path", ["plain", "fused"])
@pytest.mark.parametrize("term", ["contact", "sdf", "reg"])
def test_object_variables_match_finite_differences(term, path, box):
    hand64 = load_human_hand("anny", dtype=torch.float64)
    init, poses, targets = _deep_case(T=4)
    objective = HOIObjective(hand64, init, box, poses, targets, REFINE, dtype=torch.float64)
    variables = objective.initial_variables()
    assert len(variables) == 5
    _check_object_term(objective, variables, term, path, (0.05, 0.02, 0.1, 0.03, 0.2))


def _check_object_term(objective, variables, term: str, path: str, steps) -> None:
    """Off the initial point, `term` acts and its gradient in the object's variables matches
    finite differences on the `path` ("plain" or "fused")."""
    _moved(variables, steps)
    objective.refresh(*variables)
    evaluate = objective if path == "plain" else objective.fused
    assert float(evaluate(*variables)[term].detach()) > 0  # the term acts
    _directional_check(lambda: evaluate(*variables)[term], list(variables[3:]))


def test_fused_object_gradients_equal_the_plain_ones(box):
    hand64 = load_human_hand("anny", dtype=torch.float64)
    init, poses, targets = _deep_case()
    objective = HOIObjective(hand64, init, box, poses, targets, REFINE, dtype=torch.float64)
    variables = objective.initial_variables()
    _moved(variables)
    (plain, g_plain), (fused, g_fused) = _both_paths(objective, variables)
    for k in plain:
        assert fused[k] == pytest.approx(plain[k], rel=1e-10), k
    for a, b in zip(g_plain, g_fused, strict=True):
        assert torch.allclose(a, b, rtol=1e-8, atol=1e-11)
    assert float(g_fused[4].norm()) > 0 and float(g_fused[3].norm()) > 0  # the object is pulled


def test_fixed_object_is_the_default_and_unchanged(hand, box):
    """Off by default; on, with object anchors too stiff to move it, the hand's solve is the
    fixed-object one (Adam's steps are scale-free, so a stiff anchor keeps the object within a
    fraction of a step, not exactly)."""
    init, poses, targets = _deep_case()
    cfg = HOISolveConfig(iterations=40)
    assert not cfg.refine_object
    fixed = solve_hoi(hand, init, box, poses, targets, cfg)
    assert fixed.object_poses is None
    stiff = HOISolveConfig(iterations=40, refine_object=True, reg_object_rot=1e9, reg_object_transl=1e9)
    moving = solve_hoi(hand, init, box, poses, targets, stiff)
    assert np.abs(moving.object_poses - poses).max() < 1e-3
    assert np.abs(moving.hand.transl - fixed.hand.transl).max() < 5e-4


def test_object_shares_the_contact_correction(hand, box):
    """Targets 2 cm from their vertices along x (the tracker put the object 2 cm off): with the
    object's pose free, hand and object meet between their imports, each moving part of the way,
    and the hand moves less than with the object fixed."""
    T = 6
    init = _pressed_hand(T, depth=-0.01)   # 1 cm above the top face: no penetration
    poses = np.tile(np.eye(4), (T, 1, 1))
    v0 = trajectory_vertices(hand, init)
    idx = np.argsort(v0[0, :, 2])[:6]
    frames, vertex = np.repeat(np.arange(T), len(idx)), np.tile(idx, T)
    target = v0[frames, vertex] + [0.02, 0.0, 0.0]
    cfg = dict(iterations=300, w_sdf=0.0, reg_pose=1e3)
    fixed = solve_hoi(hand, init, box, poses, (frames, vertex, target), HOISolveConfig(**cfg))
    shared = solve_hoi(hand, init, box, poses, (frames, vertex, target),
                       HOISolveConfig(refine_object=True, **cfg))
    hand_fixed = (fixed.hand.transl - init.transl)[:, 0].mean()
    hand_shared = (shared.hand.transl - init.transl)[:, 0].mean()
    obj_shared = (shared.object_poses[:, 0, 3] - poses[:, 0, 3]).mean()
    assert hand_fixed > 0.0004 and 0.0002 < hand_shared < hand_fixed
    assert obj_shared < -0.002      # the object comes towards the hand (measured: 4 mm, hand 0.7 mm)
    # the gap that remains is smaller with both moving
    gap_fixed = 0.02 - hand_fixed
    gap_shared = 0.02 - hand_shared + obj_shared
    assert gap_shared < gap_fixed


def test_penetration_pushes_the_object_away(hand, box):
    """A palm pressed into the box and no targets: with the object free, the SDF term moves the
    object down, away from the hand, and the same iterations remove more penetration than with
    the object fixed (measured: 26 mm → 14.8 fixed, 11.6 shared)."""
    T = 4
    init = _pressed_hand(T, depth=0.008)
    poses = np.tile(np.eye(4), (T, 1, 1))
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)))

    fixed = solve_hoi(hand, init, box, poses, empty, HOISolveConfig(iterations=150))
    shared = solve_hoi(hand, init, box, poses, empty, HOISolveConfig(iterations=150, refine_object=True))
    assert (shared.object_poses[:, 2, 3] < -0.0015).all()
    assert _box_penetration(hand, box, shared.hand, shared.object_poses) < 0.9 * _box_penetration(
        hand, box, fixed.hand, poses) < 0.9 * _box_penetration(hand, box, init, poses)


def test_anisotropic_translation_anchor_weighs_depth_apart(box):
    """`reg_transl_depth` k: the anchor of a translation step along the camera ray costs k times
    one across it; the fused path's value and gradient equal the plain one's; k ≠ 1 without the
    camera is refused."""
    hand64 = load_human_hand("anny", dtype=torch.float64)
    init, poses, targets = _deep_case()
    centres = np.tile([0.0, -0.6, 0.3], (len(poses), 1))
    cfg = HOISolveConfig(reg_transl_depth=0.1, reg_pose=0, reg_rot=0, reg_transl_accel=0, reg_rot_accel=0,
                         reg_pose_velocity=0)
    objective = HOIObjective(hand64, init, box, poses, targets, cfg, dtype=torch.float64,
                             camera_centres=centres)
    ray = init.transl - centres
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    across = np.cross(ray, [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    pose, d_rot, t_cm = objective.initial_variables()
    for step, expected in ((ray, 0.1), (across, 1.0)):
        t = t_cm + torch.as_tensor(step)   # 1 cm per frame
        assert float(objective._reg(pose, d_rot, t).detach()) == pytest.approx(expected, rel=1e-9)
        fused = _Regulariser.apply(pose, d_rot, t, objective).detach()
        assert float(fused) == pytest.approx(expected, rel=1e-9)
    full = HOIObjective(hand64, init, box, poses, targets, HOISolveConfig(reg_transl_depth=0.1),
                        dtype=torch.float64, camera_centres=centres)
    variables = full.initial_variables()
    with torch.no_grad():
        for x, step in zip(variables, (0.05, 0.02, 0.1), strict=True):
            x.add_(step)
    (plain, g_plain), (fused, g_fused) = _both_paths(full, variables)
    assert fused["reg"] == pytest.approx(plain["reg"], rel=1e-12)
    for a, b in zip(g_plain, g_fused, strict=True):
        assert torch.allclose(a, b, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="camera centres"):
        HOIObjective(hand64, init, box, poses, targets, HOISolveConfig(reg_transl_depth=0.1))


def test_a_weak_depth_anchor_lets_contacts_move_the_hand_along_the_ray(hand, box):
    """Targets 2 cm deeper along the camera ray than the hand's vertices: with k = 0.05 the solve
    moves the hand further along the ray than with the isotropic anchor, and no further across it."""
    T = 4
    init = _pressed_hand(T, depth=-0.03)   # 3 cm above the top face: no penetration
    poses = np.tile(np.eye(4), (T, 1, 1))
    centres = np.tile([-0.03, 0.0, 0.7], (T, 1))   # a camera above: the ray is ≈ −z
    verts = trajectory_vertices(hand, init)
    ids = np.array([100, 200, 300, 400])
    frames = np.repeat(np.arange(T), len(ids))
    vertex = np.tile(ids, T)
    ray = init.transl - centres
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    target = verts[frames, vertex] + 0.02 * ray[frames]
    moved = {}
    for k in (1.0, 0.05):
        cfg = HOISolveConfig(iterations=600, reg_transl_depth=k, contact_scale=0.0)
        out = solve_hoi(hand, init, box, poses, (frames, vertex, target), cfg, camera_centres=centres)
        d = out.hand.transl - init.transl
        along = np.einsum("ti,ti->t", d, ray)
        moved[k] = (float(along.mean()), float(np.linalg.norm(d - along[:, None] * ray, axis=1).mean()))
    assert moved[0.05][0] > moved[1.0][0] + 0.003
    assert moved[0.05][1] <= moved[1.0][1] + 0.001


# -- the object along its camera ray only (`object_freedom: depth`) ------------------------------

RAY_CAMERA = np.array([0.3, -0.5, 0.6])   # oblique: the object's ray mixes all three axes


def _ray_objective(hand_model, box, **cfg):
    init, poses, targets = _deep_case(T=4)
    centres = np.tile(RAY_CAMERA, (len(poses), 1))
    config = HOISolveConfig(refine_object=True, object_freedom="depth", reg_object_transl_depth=0.1, **cfg)
    return HOIObjective(hand_model, init, box, poses, targets, config, dtype=torch.float64,
                        camera_centres=centres), poses, centres


@pytest.mark.parametrize("path", ["plain", "fused"])
@pytest.mark.parametrize("term", ["contact", "sdf", "reg"])
def test_object_depth_variable_matches_finite_differences(term, path, box):
    hand64 = load_human_hand("anny", dtype=torch.float64)
    objective, _, _ = _ray_objective(hand64, box)
    variables = objective.initial_variables()
    assert [tuple(x.shape) for x in variables[3:]] == [(4, 1)]   # one step per frame
    _check_object_term(objective, variables, term, path, (0.05, 0.02, 0.1, 0.3))


def test_object_depth_fused_gradients_equal_the_plain_ones(box):
    hand64 = load_human_hand("anny", dtype=torch.float64)
    objective, _, _ = _ray_objective(hand64, box)
    variables = objective.initial_variables()
    _moved(variables, steps=(0.05, 0.02, 0.1, 0.3))
    (plain, g_plain), (fused, g_fused) = _both_paths(objective, variables)
    for k in plain:
        assert fused[k] == pytest.approx(plain[k], rel=1e-10), k
    for a, b in zip(g_plain, g_fused, strict=True):
        assert torch.allclose(a, b, rtol=1e-8, atol=1e-11)
    assert float(g_fused[3].norm()) > 0   # the object is pulled


def test_object_depth_anchor_value(box):
    """The anchor of a step s along the ray is reg_object_transl · k_o · s² (no lateral part)."""
    hand64 = load_human_hand("anny", dtype=torch.float64)
    objective, _, _ = _ray_objective(hand64, box, reg_object_transl=2.0, reg_object_transl_accel=0.0)
    s = torch.full((4, 1), 3.0, dtype=torch.float64)
    value = objective._object_reg(*objective.object_correction((s,)))
    assert float(value) == pytest.approx(2.0 * 0.1 * 9.0, rel=1e-9)


def test_object_moves_along_its_ray_only(hand, box):
    """A hand pressed into the box, no targets: with `object_freedom: depth` the SDF term moves
    the object, only along its camera ray (no lateral step, the rotation exactly the imported
    one), and less penetration remains than with the object fixed."""
    T = 4
    init = _pressed_hand(T, depth=0.008)
    poses = np.tile(np.eye(4), (T, 1, 1))
    centres = np.tile(RAY_CAMERA, (T, 1))
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)))
    cfg = dict(iterations=150, refine_object=True, reg_object_transl_depth=0.1)
    ray_only = solve_hoi(hand, init, box, poses, empty, HOISolveConfig(object_freedom="depth", **cfg),
                         camera_centres=centres)
    fixed = solve_hoi(hand, init, box, poses, empty, HOISolveConfig(iterations=150), camera_centres=centres)
    ray = -RAY_CAMERA / np.linalg.norm(RAY_CAMERA)
    step = ray_only.object_poses[:, :3, 3] - poses[:, :3, 3]
    along = step @ ray
    assert np.abs(along).min() > 0.001                              # it moved …
    assert np.abs(step - along[:, None] * ray).max() < 1e-6          # … along the ray only
    assert np.array_equal(ray_only.object_poses[:, :3, :3], poses[:, :3, :3])

    assert (_box_penetration(hand, box, ray_only.hand, ray_only.object_poses)
            < 0.9 * _box_penetration(hand, box, fixed.hand, poses))


def test_object_depth_needs_the_camera_and_a_known_freedom(box):
    hand64 = load_human_hand("anny", dtype=torch.float64)
    init, poses, targets = _deep_case(T=4)
    with pytest.raises(ValueError, match="camera centres"):
        HOIObjective(hand64, init, box, poses, targets,
                     HOISolveConfig(refine_object=True, object_freedom="depth"))
    with pytest.raises(ValueError, match="object_freedom must be one of pose, depth, got 'ray'"):
        HOIObjective(hand64, init, box, poses, targets,
                     HOISolveConfig(refine_object=True, object_freedom="ray"))

"""MANO backend against an independent numpy LBS on a generated MANO-format pickle."""

from __future__ import annotations

import pickle
import sys
import types

import numpy as np
import pytest
import scipy.sparse
import torch

from c2dex_flow.hand import load_human_hand, read_pickle_without_chumpy

PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
TIPS = {"right": [745, 317, 444, 556, 673], "left": [745, 317, 445, 556, 673]}
# manopth's reorder of (16 joints + 5 tips) into wrist, thumb, index, middle, ring, little.
REORDER = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20]


# -- a MANO-format pickle with chumpy-style objects ----------------------------------------


def _chumpy_modules():
    """Modules named chumpy / chumpy.ch holding a Ch class that pickles like chumpy's."""
    chumpy = types.ModuleType("chumpy")
    ch = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = np.asarray(x)

        def __getstate__(self):  # chumpy pickles its __dict__ minus caches
            return {"x": self.x, "_dirty_vars": set(), "dterms": ()}

    Ch.__module__ = "chumpy.ch"
    Ch.__qualname__ = "Ch"
    ch.Ch = Ch
    chumpy.ch = ch
    return chumpy, ch, Ch


def _fake_mano(rng: np.random.Generator) -> dict:
    v = 778
    j_reg = np.zeros((16, v))
    for j in range(16):
        idx = rng.choice(v, 20, replace=False)
        w = rng.random(20)
        j_reg[j, idx] = w / w.sum()
    weights = rng.dirichlet(np.full(16, 0.3), size=v)
    return {
        "v_template": 0.05 * rng.standard_normal((v, 3)),
        "shapedirs": 0.01 * rng.standard_normal((v, 3, 10)),
        "posedirs": 0.01 * rng.standard_normal((v, 3, 135)),
        "J_regressor": scipy.sparse.csc_matrix(j_reg),
        "weights": weights,
        "kintree_table": np.array([[4294967295] + PARENTS[1:], list(range(16))], dtype=np.int64),
        "f": rng.integers(0, v, size=(1538, 3)).astype(np.uint32),
        "hands_components": rng.standard_normal((45, 45)),
        "hands_mean": 0.2 * rng.standard_normal(45),
        "hands_coeffs": rng.standard_normal((1554, 45)),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }


CHUMPY_KEYS = ("v_template", "shapedirs", "posedirs", "weights", "hands_components")


def _write_mano(path, data: dict) -> None:
    chumpy, ch, Ch = _chumpy_modules()
    saved = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = chumpy, ch
    try:
        wrapped = {k: (Ch(v) if k in CHUMPY_KEYS else v) for k, v in data.items()}
        with open(path, "wb") as f:
            pickle.dump(wrapped, f, protocol=2)
    finally:
        for k, mod in saved.items():
            if mod is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = mod


@pytest.fixture(scope="module")
def mano_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("mano")
    rng = np.random.default_rng(0)
    data = {"right": _fake_mano(rng), "left": _fake_mano(rng)}
    _write_mano(d / "MANO_RIGHT.pkl", data["right"])
    _write_mano(d / "MANO_LEFT.pkl", data["left"])
    return d, data


# -- the independent reference -----------------------------------------------------------


def _rodrigues(r: np.ndarray) -> np.ndarray:
    theta = np.linalg.norm(r)
    if theta < 1e-12:
        return np.eye(3)
    k = r / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * kx @ kx


def _homogeneous(rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    return m


def reference_mano(data, hand_angles, betas, global_rot, transl, side):
    """One frame of MANO, written from the model definition: shape, pose blend, chain, LBS."""
    j_reg = data["J_regressor"].toarray()
    v_shaped = data["v_template"] + data["shapedirs"].dot(betas)
    joints = j_reg.dot(v_shaped)
    full = np.concatenate([global_rot, hand_angles]).reshape(16, 3)
    rots = [_rodrigues(p) for p in full]
    feature = np.concatenate([(r - np.eye(3)).ravel() for r in rots[1:]])
    v_posed = v_shaped + data["posedirs"].dot(feature)
    chain = [_homogeneous(rots[0], joints[0])]
    for i in range(1, 16):
        p = PARENTS[i]
        chain.append(chain[p] @ _homogeneous(rots[i], joints[i] - joints[p]))
    skinning = []
    for i in range(16):
        moved = chain[i] @ np.append(joints[i], 0.0)
        a = chain[i].copy()
        a[:3, 3] -= moved[:3]
        skinning.append(a)
    blend = np.einsum("vj,jab->vab", data["weights"], np.stack(skinning))
    homo = np.concatenate([v_posed, np.ones((778, 1))], axis=1)
    verts = np.einsum("vab,vb->va", blend, homo)[:, :3] + transl
    posed_joints = np.stack([c[:3, 3] for c in chain]) + transl
    keypoints = np.concatenate([posed_joints, verts[TIPS[side]]])[REORDER]
    return verts, posed_joints, keypoints


# -- tests ----------------------------------------------------------------------------------


def test_reads_chumpy_pickle_without_chumpy(mano_dir):
    d, data = mano_dir
    assert "chumpy" not in sys.modules
    raw = read_pickle_without_chumpy(d / "MANO_RIGHT.pkl")
    for key in CHUMPY_KEYS:
        assert isinstance(raw[key], np.ndarray)
        np.testing.assert_array_equal(raw[key], data["right"][key])
    assert scipy.sparse.issparse(raw["J_regressor"])
    assert raw["bs_style"] == "lbs"


@pytest.mark.parametrize(
    "side, options",
    [
        ("right", {}),
        ("right", {"use_pca": True, "num_pca": 45, "flat_hand_mean": False}),
        ("right", {"use_pca": True, "num_pca": 12, "flat_hand_mean": True}),
        ("left", {"flat_hand_mean": False}),
    ],
)
def test_matches_reference(mano_dir, side, options):
    d, data = mano_dir
    raw = data[side]
    hand = load_human_hand("mano", side=side, model_dir=d, dtype=torch.float64, **options)
    rng = np.random.default_rng(1)
    frames = 3
    use_pca = options.get("use_pca", False)
    ncomps = options.get("num_pca", 45)
    pose = rng.standard_normal((frames, ncomps if use_pca else 45)) * 0.5
    betas = rng.standard_normal(10)
    grot = rng.standard_normal((frames, 3))
    transl = rng.standard_normal((frames, 3))
    out = hand(torch.tensor(pose), torch.tensor(betas), torch.tensor(grot), torch.tensor(transl))
    assert out.vertices.shape == (frames, 778, 3)
    assert out.keypoints.shape == (frames, 21, 3)
    assert out.faces.shape == (1538, 3)
    for t in range(frames):
        angles = pose[t] @ raw["hands_components"][:ncomps] if use_pca else pose[t]
        if not options.get("flat_hand_mean", True):
            angles = angles + raw["hands_mean"]
        verts, joints, keypoints = reference_mano(raw, angles, betas, grot[t], transl[t], side)
        np.testing.assert_allclose(out.vertices[t].numpy(), verts, atol=1e-10)
        np.testing.assert_allclose(out.joints[t].numpy(), joints, atol=1e-10)
        np.testing.assert_allclose(out.keypoints[t].numpy(), keypoints, atol=1e-10)


def test_keypoint_order(mano_dir):
    d, _ = mano_dir
    hand = load_human_hand("mano", model_dir=d, dtype=torch.float64)
    out = hand(0.3 * torch.randn(2, 45), None, torch.randn(2, 3))
    kp, joints, verts = out.keypoints, out.joints, out.vertices
    torch.testing.assert_close(kp[:, 0], joints[:, 0])
    torch.testing.assert_close(kp[:, 1:4], joints[:, 13:16])  # thumb 1-3
    torch.testing.assert_close(kp[:, 5:8], joints[:, 1:4])  # index
    torch.testing.assert_close(kp[:, 9:12], joints[:, 4:7])  # middle
    torch.testing.assert_close(kp[:, 13:16], joints[:, 10:13])  # ring
    torch.testing.assert_close(kp[:, 17:20], joints[:, 7:10])  # little
    torch.testing.assert_close(kp[:, [4, 8, 12, 16, 20]], verts[:, TIPS["right"]])


def test_gradients_match_finite_differences(mano_dir):
    d, _ = mano_dir
    hand = load_human_hand("mano", model_dir=d, dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    pose = (0.4 * torch.randn(2, 45, generator=gen, dtype=torch.float64)).requires_grad_()
    grot = torch.randn(2, 3, generator=gen, dtype=torch.float64).requires_grad_()
    transl = torch.randn(2, 3, generator=gen, dtype=torch.float64).requires_grad_()
    betas = torch.randn(10, generator=gen, dtype=torch.float64).requires_grad_()

    def f(p, r, t, b):
        out = hand(p, b, r, t)
        return out.keypoints, out.vertices[:, ::37], out.normals[:, ::53]

    assert torch.autograd.gradcheck(f, (pose, grot, transl, betas), fast_mode=True)


def test_fix_left_shapedirs(mano_dir):
    d, data = mano_dir
    plain = load_human_hand("mano", "left", model_dir=d, dtype=torch.float64)
    fixed = load_human_hand(
        "mano", "left", model_dir=d, dtype=torch.float64, fix_left_shapedirs=True
    )
    betas = torch.zeros(10, dtype=torch.float64)
    betas[0] = 1.0
    delta_plain = plain.rest(betas).vertices[0] - plain.rest(None).vertices[0]
    delta_fixed = fixed.rest(betas).vertices[0] - fixed.rest(None).vertices[0]
    torch.testing.assert_close(delta_fixed[:, 0], -delta_plain[:, 0])
    torch.testing.assert_close(delta_fixed[:, 1:], delta_plain[:, 1:])


def test_missing_model_dir_names_the_expected_files(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"MANO_RIGHT\.pkl.*MANO_LEFT\.pkl.*model_dir="):
        load_human_hand("mano", model_dir=tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match=r"nowhere/MANO_LEFT\.pkl"):
        load_human_hand("mano", side="left", model_dir=tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="model_dir="):
        load_human_hand("mano")


def test_bad_file_names_the_key(tmp_path):
    data = _fake_mano(np.random.default_rng(2))
    del data["posedirs"]
    _write_mano(tmp_path / "MANO_RIGHT.pkl", data)
    with pytest.raises(ValueError, match=r"MANO_RIGHT\.pkl: missing key 'posedirs'"):
        load_human_hand("mano", model_dir=tmp_path)
    data = _fake_mano(np.random.default_rng(2))
    data["weights"] = data["weights"][:, :15]
    _write_mano(tmp_path / "MANO_RIGHT.pkl", data)
    with pytest.raises(ValueError, match=r"'weights' has shape \(778, 15\)"):
        load_human_hand("mano", model_dir=tmp_path)

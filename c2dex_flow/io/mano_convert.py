"""MANO parameter conversions for dataset ground truth: PCA → axis-angle, wrist → transl, frames.

`HOITrack` hands use the flat-hand-mean MANO layout of smplx: a vertex is posed as
`v = R (LBS(v_rest) - J0) + J0 + transl`, J0 being the shaped rest wrist
`(J_regressor @ (v_template + shapedirs · betas))[0]`. So the posed wrist is `J0 + transl`,
whatever the pose, and a rigid change of frame `x → A x + b` maps (R, transl) to
`(A R, A (J0 + transl) + b - J0)`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def load_mano_hand(model_file: Path | str, side: str):
    """The MANO backend for `side` in float64 (axis-angle input, flat hand mean)."""
    import torch

    from c2dex_flow.hand import load_human_hand

    return load_human_hand("mano", side, model_dir=model_file, dtype=torch.float64)


def rest_wrist(hand, betas: np.ndarray) -> np.ndarray:
    """(3,) the shaped rest wrist J0 of a hand model (its rest state) for a (10,) shape vector."""
    import torch

    with torch.no_grad():
        shape = torch.as_tensor(np.asarray(betas, np.float64).reshape(1, -1), dtype=hand.dtype)
        return hand.rest(shape).joints[0, 0].cpu().numpy().astype(np.float64)


def pca_basis(model_file: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """(hands_components (45, 45), hands_mean (45,)) of a MANO model file."""
    from c2dex_flow.hand.mano_pickle import load_mano_data

    data = load_mano_data(Path(model_file))
    return data.hands_components, data.hands_mean


def pca_to_axis_angle(pca: np.ndarray, components: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """(T, k) PCA coefficients → (T, 15, 3) full finger axis-angles `pca @ components[:k] + mean`.

    This is manopth's `use_pca=True, flat_hand_mean=False` (DexYCB); the result is the pose of
    a flat-hand-mean model (nothing is subtracted).
    """
    pca = np.asarray(pca, np.float64)
    full = pca @ np.asarray(components, np.float64)[: pca.shape[1]] + np.asarray(mean, np.float64)
    return full.reshape(len(pca), 15, 3)


def wrist_to_transl(wrist: np.ndarray, j0: np.ndarray) -> np.ndarray:
    """MANO `transl` that puts the posed wrist at `wrist` (manopth `center_idx=0` + `trans`)."""
    return np.asarray(wrist, np.float64) - np.asarray(j0, np.float64)


def hand_to_frame(rot: np.ndarray, transl: np.ndarray, j0: np.ndarray,
                  transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rot (T,3,3), transl (T,3)) after the rigid map `transform` ((4,4) or (T,4,4)): same vertices."""
    transform = np.asarray(transform, np.float64)
    A, b = transform[..., :3, :3], transform[..., :3, 3]
    wrist = np.asarray(transl, np.float64) + j0
    wrist_new = np.einsum("...ij,...j->...i", A, wrist) + b
    return A @ np.asarray(rot, np.float64), wrist_new - j0

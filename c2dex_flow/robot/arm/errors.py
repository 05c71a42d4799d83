"""Bad input to the arm modules: one line that names the argument and the problem."""

from __future__ import annotations

import numpy as np


class ArmInputError(ValueError):
    """An argument of the arm loader, placement or IK is malformed (shape, NaN, unknown name)."""


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ArmInputError(f"{name} {value!r}: expected one of {', '.join(choices)}")
    return str(value)


def check_poses(name: str, poses: object, single: bool = False) -> np.ndarray:
    """(T, 4, 4) (or (4, 4) with `single`) finite rigid transforms as float64."""
    arr = np.asarray(poses, dtype=np.float64)
    want = (4, 4) if single else (None, 4, 4)
    if arr.ndim != len(want) or arr.shape[-2:] != (4, 4) or (not single and arr.shape[0] < 1):
        shape = "(4, 4)" if single else "(T, 4, 4) with T >= 1"
        raise ArmInputError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr.reshape(-1, 16)).all(axis=1)).ravel()
        where = "" if single else f" (frames {bad[:5].tolist()}{'…' if len(bad) > 5 else ''})"
        raise ArmInputError(f"{name}: contains NaN or inf{where}")
    rot = arr[..., :3, :3]
    ortho = np.abs(np.swapaxes(rot, -1, -2) @ rot - np.eye(3)).max(axis=(-2, -1))
    det = np.linalg.det(rot)
    if (ortho > 1e-4).any() or (det < 0).any() or not np.allclose(arr[..., 3, :], [0, 0, 0, 1]):
        raise ArmInputError(f"{name}: not a rigid transform (rotation not orthonormal with det +1, "
                            f"or last row not 0 0 0 1)")
    return arr


def check_vector(name: str, value: object, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ArmInputError(f"{name}: expected shape ({n},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ArmInputError(f"{name}: contains NaN or inf")
    return arr


def check_positive(name: str, value: object) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ArmInputError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ArmInputError(f"{name}: expected a finite number > 0, got {value!r}")
    return v

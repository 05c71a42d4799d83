"""End-to-end execution metrics: the simulated object trajectory against the true one.

- ATE-position: mean over frames of ‖t_sim − t_gt‖ (m);
- ATE-rotation: mean over frames of the geodesic angle between R_sim and R_gt (rad,
  `metrics.pose.rotation_angle`);
- success at (τ_t, τ_R): the execution is complete and valid (every frame finite, no
  simulation instability, no early termination) and ATE-position ≤ τ_t and
  ATE-rotation ≤ τ_R. Relaxed (0.10 m, 1.00 rad), strict (0.10 m, 0.50 rad).

An incomplete or invalid execution is a failure and its ATEs are reported as NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pose import rotation_angle, translation_error

RELAXED = (0.10, 1.00)   # (m, rad)
STRICT = (0.10, 0.50)


@dataclass(frozen=True)
class ExecutionMetrics:
    ate_pos_m: float
    ate_rot_rad: float
    success_relaxed: bool
    success_strict: bool
    valid: bool


def execution_errors(rot: np.ndarray, transl: np.ndarray, rot_gt: np.ndarray, transl_gt: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, (‖t_sim − t_gt‖ (T,) m, geodesic angle (T,) rad): the terms the ATEs average
    (NaN where the execution diverged)."""
    return (translation_error(np.asarray(transl, np.float64), np.asarray(transl_gt, np.float64)),
            rotation_angle(np.asarray(rot, np.float64), np.asarray(rot_gt, np.float64)))


def execution_metrics(rot: np.ndarray, transl: np.ndarray, rot_gt: np.ndarray, transl_gt: np.ndarray,
                      complete: bool = True) -> ExecutionMetrics:
    """Metrics of an executed object trajectory (T, 3, 3), (T, 3) against the truth; `complete`
    False (an early termination or a divergence) makes it a failure."""
    rot, transl = np.asarray(rot, np.float64), np.asarray(transl, np.float64)
    rot_gt, transl_gt = np.asarray(rot_gt, np.float64), np.asarray(transl_gt, np.float64)
    if rot.shape != rot_gt.shape or transl.shape != transl_gt.shape or len(transl) == 0:
        raise ValueError(f"execution metrics: shapes {rot.shape}/{transl.shape} against the truth's "
                         f"{rot_gt.shape}/{transl_gt.shape}")
    valid = bool(complete and np.isfinite(rot).all() and np.isfinite(transl).all())
    if not valid:
        return ExecutionMetrics(float("nan"), float("nan"), False, False, False)
    pos_t, ang_t = execution_errors(rot, transl, rot_gt, transl_gt)
    pos, ang = float(pos_t.mean()), float(ang_t.mean())
    return ExecutionMetrics(pos, ang, pos <= RELAXED[0] and ang <= RELAXED[1],
                            pos <= STRICT[0] and ang <= STRICT[1], True)
